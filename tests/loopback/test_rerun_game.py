"""A real lockstep game on two perimeter-sim processes, recorded with Rerun, read back and viewed in a browser.

The recording is read with the SDK's own reader (``rr.chunk.RrdReader``); the browser test serves it in the
web viewer on 127.0.0.1 and screenshots it in headless Chromium over the DevTools pipe.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rerun")

from perimeter_mav.records import GameResult, TickRecord
from perimeter_mav.runner.demo import run_sim_game
from perimeter_mav.scenario import load_scenario
from perimeter_mav.telemetry import make_recorder, record_result
from perimeter_mav.telemetry import rerun_recorder as rrec
from perimeter_mav.telemetry.rrd_read import read_rrd
from perimeter_mav.telemetry.screenshot import find_chromium, screenshot_rrd

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]


class TeeRecorder:
    """Forwards to the Rerun recorder and keeps what the runner handed over."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.ticks: list[TickRecord] = []
        self.events: list[tuple[float, str]] = []

    def scene(self, **kw: float) -> None:
        self.inner.scene(**kw)

    def tick(self, record: TickRecord) -> None:
        self.ticks.append(record)
        self.inner.tick(record)

    def event(self, t_s: float, text: str, level: str = "info") -> None:
        self.events.append((t_s, text))
        self.inner.event(t_s, text)

    def finish(self, result: GameResult) -> None:
        record_result(self.inner, result)

    def close(self) -> None:
        self.inner.close()


@pytest.fixture(scope="module")
def game(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[str, Any], TeeRecorder]:
    s = dataclasses.replace(load_scenario(str(REPO / "mission" / "demo.toml")), R_m=3.0, r0_m=6.0)
    path = str(tmp_path_factory.mktemp("game") / "game.rrd")
    inner = make_recorder(
        rrd_path=path, rerun=None, rerun_url=None, nu=s.nu, defender_speed_mps=s.defender_speed_mps
    )
    tee = TeeRecorder(inner)
    try:
        played = run_sim_game(s, lockstep=True, recorder=tee, log=lambda _msg: None)
        record_result(tee, played)
        result = played.to_json()
    finally:
        tee.close()
    assert result.get("error") is None, result.get("error")
    return path, result, tee


def test_recording_holds_the_game(game: tuple[str, dict[str, Any], TeeRecorder]) -> None:
    path, result, tee = game
    c = read_rrd(path)
    # the static scene
    for entity in (
        rrec.SCENE_HEMISPHERE,
        rrec.SCENE_BASE_CIRCLE,
        rrec.SCENE_GROUND,
        rrec.SCENE_AXES,
        rrec.SCENE_FENCE,
    ):
        assert entity in c.static_entities(), entity
    base = np.array(c.entities[rrec.SCENE_BASE_CIRCLE].static["LineStrips3D:strips"][0])
    np.testing.assert_allclose(np.hypot(base[:, 0], base[:, 1]), 3.0, rtol=1e-6)
    # one row per logged tick for every per-tick entity
    n = result["loop"]["ticks"]
    assert n == len(tee.ticks) > 10
    counts = c.row_counts()
    for entity in tee.inner.per_tick_entities:
        assert counts.get(entity) == n, entity
        assert [r["tick"] for r in c.entities[entity].rows] == [t.tick for t in tee.ticks]
    # positions in the recording equal the positions the runner logged (float32 in Rerun)
    for entity, key in ((rrec.D_BODY, "defender_pos_g_m"), (rrec.A_BODY, "intruder_pos_g_m")):
        got = np.array([r[0] for r in c.entities[entity].column("Transform3D:translation")])
        np.testing.assert_allclose(got, [getattr(t, key) for t in tee.ticks], atol=1e-5)
        times = [r["sim_time"] for r in c.entities[entity].rows]
        np.testing.assert_allclose(times, [t.t_s for t in tee.ticks], atol=1e-9)
    # ... and the terminal positions equal those of the result JSON
    for entity, key in ((rrec.D_TERMINAL, "defender_final_g_m"), (rrec.A_TERMINAL, "intruder_final_g_m")):
        (row,) = c.entities[entity].rows
        np.testing.assert_allclose(row["Points3D:positions"][0], result[key], atol=1e-5)
        assert row["sim_time"] == pytest.approx(result["t_final_s"], abs=1e-9)
    # the last logged tick is where the vehicles were one tick before the terminal event
    last = tee.ticks[-1]
    assert np.linalg.norm(np.array(result["intruder_final_g_m"])[:2] - last.intruder_pos_g_m[:2]) < 0.2
    # events: the runner's and the terminal one
    texts = [r["TextLog:text"][0] for r in c.entities[rrec.EVENTS].rows]
    assert any(t.endswith("] game start") for t in texts)
    terminal = f"terminal event: {result['terminal_event']}"
    assert any(t.startswith(terminal) for t in texts), texts
    assert all(any(t.endswith(f"] {text}") for t in texts) for _, text in tee.events)
    # the recorder stayed cheap
    stats = tee.inner.stats()
    assert stats["ticks"] == n and stats["tick_cost_us_median"] < 1000.0


@pytest.mark.extended  # 40 s of software rendering; `view --web` itself is in test_rerun_serve
@pytest.mark.skipif(
    find_chromium() is None, reason="chromium is not installed (Debian: apt-get install -y chromium)"
)
def test_web_viewer_shows_the_recording_in_headless_chromium(
    game: tuple[str, dict[str, Any], TeeRecorder], tmp_path: Path
) -> None:
    path, _, _ = game
    out = tmp_path / "web.png"
    before = _own_children()
    png, stats = screenshot_rrd(path, str(out), wait_s=45.0)
    assert out.read_bytes() == png
    assert stats.looks_rendered(), stats
    assert _own_children() <= before  # the web viewer and Chromium (their process groups) are gone


def _own_children() -> set[int]:
    """Live (non-zombie) child processes of this test process."""
    pids = set()
    me = str(os.getpid())
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[1] == me and fields[0] != "Z":
            pids.add(int(entry))
    return pids
