"""A screenshot of a recording in the web viewer, taken by headless Chromium over the DevTools protocol.

``python -m perimeter_mav.telemetry.screenshot REC.rrd OUT.png [--wait-s S]``. The web viewer is served on
127.0.0.1 (:func:`perimeter_mav.telemetry.viewer.start_web_viewer`); Chromium is driven through
``--remote-debugging-pipe`` (file descriptors 3 and 4), so it opens no debugging port at all. The page is
left to load and render in real time (``--virtual-time-budget`` screenshots come out blank or "Loading"),
polling until the 3D view shows the scene's colours. Both processes run in process groups of their own and are
stopped as a whole. Uses the standard library, numpy and Pillow (for the pixel checks).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perimeter_mav.telemetry.viewer import RecorderError, start_web_viewer

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-unsafe-swiftshader",  # WebGL on the software rasteriser (no GPU here)
    "--remote-debugging-pipe",
)
BASE_CIRCLE_RGB = (255, 215, 0)  # the recorder's colour of the base circle and of B


def find_chromium() -> str | None:
    """The path of a Chromium / Chrome binary on PATH, or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass(frozen=True, slots=True)
class PixelStats:
    """How much a screenshot region shows."""

    std: float  # standard deviation of the grey levels, 0..255
    colours: int  # distinct colours (after 4-bit quantisation)
    base_circle_px: int  # pixels close to the base circle's colour

    def looks_rendered(self) -> bool:
        """True when the region holds a drawn scene: texture, colours, and the base circle."""
        return self.std > 8.0 and self.colours > 40 and self.base_circle_px > 30


def pixel_stats(png: bytes, box: tuple[float, float, float, float] = (0.0, 0.06, 0.6, 0.95)) -> PixelStats:
    """Statistics of a region of a PNG; ``box`` as fractions (left, top, right, bottom) of the image."""
    import numpy as np
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    w, h = img.size
    region = np.asarray(
        img.crop((int(box[0] * w), int(box[1] * h), int(box[2] * w), int(box[3] * h)))
    ).astype(int)
    grey = region @ np.array([299, 587, 114]) / 1000.0
    std = float(grey.std())
    q = region[::2, ::2] >> 4
    quant = np.unique(q[..., 0] * 256 + q[..., 1] * 16 + q[..., 2])
    tr, tg, _ = BASE_CIRCLE_RGB
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    gold = int(np.count_nonzero((np.abs(r - tr) < 40) & (np.abs(g - tg) < 45) & (b < 90)))
    return PixelStats(std=std, colours=int(quant.size), base_circle_px=gold)


class _Pipe:
    """The DevTools protocol over Chromium's ``--remote-debugging-pipe`` (NUL-terminated JSON)."""

    def __init__(self, w_fd: int, r_fd: int) -> None:
        self.w_fd, self.r_fd = w_fd, r_fd
        self.buf = b""
        self.next_id = 0

    def call(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> Any:
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w_fd, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" in self.buf:
                raw, self.buf = self.buf.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self.next_id:
                    if "error" in reply:
                        raise RecorderError(f"chromium {method}: {reply['error'].get('message')}")
                    return reply.get("result", {})
            chunk = os.read(self.r_fd, 1 << 20)
            if not chunk:
                raise RecorderError(f"chromium closed its DevTools pipe during {method}")
            self.buf += chunk


def _stop_group(proc: subprocess.Popen[bytes], timeout_s: float = 3.0) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout_s)
            break
        except subprocess.TimeoutExpired:
            continue
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


def screenshot_url(
    url: str,
    *,
    chromium: str | None = None,
    size: tuple[int, int] = (1400, 900),
    wait_s: float = 60.0,
    min_wait_s: float = 6.0,
) -> tuple[bytes, PixelStats]:
    """Load ``url`` in headless Chromium and return a PNG once the 3D view looks rendered (or at ``wait_s``)."""
    exe = chromium or find_chromium()
    if exe is None:
        raise RecorderError("chromium is not installed (Debian: apt-get install -y chromium)")
    profile = tempfile.mkdtemp(prefix="pm-chromium-")
    r_cmd, w_cmd = os.pipe()  # we write commands; chromium reads fd 3
    r_res, w_res = os.pipe()  # chromium writes replies on fd 4

    def child_fds() -> None:  # runs in the child: move the pipe ends to fds 3 and 4, inheritable
        a, b = os.dup(r_cmd), os.dup(w_res)
        os.dup2(a, 3)
        os.dup2(b, 4)

    proc = subprocess.Popen(
        [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}", url],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=child_fds,  # only dup2 between fork and exec
        close_fds=False,
        start_new_session=True,
    )
    os.close(r_cmd)
    os.close(w_res)
    try:
        cdp = _Pipe(w_cmd, r_res)
        targets = cdp.call("Target.getTargets")["targetInfos"]
        page = next((t for t in targets if t.get("type") == "page"), None)
        if page is None:
            raise RecorderError("chromium opened no page")
        session = cdp.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})[
            "sessionId"
        ]
        start = time.monotonic()
        png, stats = b"", PixelStats(0.0, 0, 0)
        while True:
            time.sleep(2.0)
            png = base64.b64decode(cdp.call("Page.captureScreenshot", {"format": "png"}, session)["data"])
            stats = pixel_stats(png)
            elapsed = time.monotonic() - start
            if (stats.looks_rendered() and elapsed >= min_wait_s) or elapsed >= wait_s:
                return png, stats
    finally:
        with contextlib.suppress(OSError):
            os.close(w_cmd)
        _stop_group(proc)
        with contextlib.suppress(OSError):
            os.close(r_res)
        shutil.rmtree(profile, ignore_errors=True)


def screenshot_rrd(
    rrd_path: str,
    out_png: str | None = None,
    *,
    wait_s: float = 60.0,
    min_wait_s: float = 6.0,
    size: tuple[int, int] = (1400, 900),
) -> tuple[bytes, PixelStats]:
    """Serve ``rrd_path`` in the web viewer on 127.0.0.1 and screenshot it; write ``out_png`` if given."""
    server = start_web_viewer([rrd_path])
    try:
        assert server.url is not None
        png, stats = screenshot_url(server.url, wait_s=wait_s, min_wait_s=min_wait_s, size=size)
    finally:
        server.stop()
    if out_png:
        Path(out_png).parent.mkdir(parents=True, exist_ok=True)
        Path(out_png).write_bytes(png)
    return png, stats


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: screenshot a recording; exit 1 if it does not look rendered."""
    ap = argparse.ArgumentParser(description="Screenshot an .rrd in the web viewer (headless Chromium).")
    ap.add_argument("rrd")
    ap.add_argument("out_png")
    ap.add_argument(
        "--wait-s", type=float, default=60.0, help="give up waiting for a rendered view after this"
    )
    ap.add_argument(
        "--min-wait-s",
        type=float,
        default=6.0,
        help="wait at least this long (the viewer plays the recording at 1x)",
    )
    ap.add_argument("--size", default="1400x900", help="window size WxH")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    try:
        _, stats = screenshot_rrd(
            args.rrd, args.out_png, wait_s=args.wait_s, min_wait_s=args.min_wait_s, size=(w, h)
        )
    except RecorderError as exc:
        print(f"error: {exc}")
        return 2
    print(
        f"{args.out_png}: grey std {stats.std:.1f}, {stats.colours} colours, {stats.base_circle_px} base-circle pixels"
    )
    return 0 if stats.looks_rendered() else 1


if __name__ == "__main__":
    raise SystemExit(main())
