"""Comparative study of defender strategies (paper, section V-B, Fig. 9): l_s / R, optimal vs baseline.

Set-up: R = 10 m, dl = 1.36 (v_D = 1.0 m/s), dl' = 0.36 (v_A = 0.6 m/s), nu = 1 assumed by both
strategies, intruder optimal; the defender reaches the base first. Each configuration is run with both
defender strategies under both readings of the terminal event (see ``runs.READINGS``).
"""

from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from mission.experiments.runs import READINGS, RunSpec, finite

R_M = 10.0
# Seven initial configurations z0 = [psi (rad), phi (rad), r / R]: the relative azimuth from 0.3 to 2.5 rad,
# the defender from low (0.1 pi) to high (0.3 pi) on the dome, the intruder at 2 R to 3 R; every one is a
# defender win in first-order play with both strategies (checked by the tests).
CONFIGS: dict[str, tuple[float, float, float]] = {
    "C1": (0.3, 0.20 * math.pi, 2.0),
    "C2": (0.6, 0.25 * math.pi, 2.0),
    "C3": (0.9, 0.30 * math.pi, 2.0),
    "C4": (1.2, 0.20 * math.pi, 2.5),
    "C5": (1.5, 0.10 * math.pi, 2.0),
    "C6": (2.0, 0.15 * math.pi, 3.0),
    "C7": (2.5, 0.10 * math.pi, 3.0),
}
STRATEGIES = ("optimal", "baseline")


def specs(
    model: str, trials: int, configs: list[str] | None = None, readings: list[str] | None = None
) -> list[RunSpec]:
    """Every run: configuration x strategy x reading x trial."""
    out = []
    for ci, cid in enumerate(configs or list(CONFIGS)):
        psi, phi, rr = CONFIGS[cid]
        for strategy in STRATEGIES:
            for reading in readings or list(READINGS):
                for k in range(trials):
                    out.append(
                        RunSpec(
                            experiment="compare",
                            model=model,
                            R_m=R_M,
                            psi0_rad=psi,
                            phi0_rad=phi,
                            r0_m=rr * R_M,
                            trial=k,
                            seed=10_000 + 100 * ci + k,  # same seed for both strategies and readings
                            config=cid,
                            strategy=strategy,
                            reading=reading,
                            vary=model == "sim" and trials > 1,
                        )
                    )
    return out


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per configuration and reading: l_s / R of both strategies (mean, std), first order and winner."""
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault((r["config"], r["reading"]), {}).setdefault(r["strategy"], []).append(r)
    out = []
    for cid, reading in sorted(groups):
        g = groups[(cid, reading)]
        rec: dict[str, Any] = {"config": cid, "reading": reading}
        psi, phi, rr = CONFIGS.get(cid, (math.nan, math.nan, math.nan))
        rec.update({"psi0_rad": psi, "phi0_rad": phi, "r0_over_R": rr})
        for strat in STRATEGIES:
            runs = g.get(strat, [])
            vals = [float(r["l_s_over_R"]) for r in runs if finite(r.get("l_s_over_R"))]
            fo = [float(r["fo_l_s_over_R"]) for r in runs if finite(r.get("fo_l_s_over_R"))]
            rec[f"{strat}_runs"] = len(runs)
            rec[f"{strat}_defender_wins"] = sum(r.get("winner") == "defender" for r in runs)
            rec[f"{strat}_l_s_over_R_mean"] = statistics.fmean(vals) if vals else None
            rec[f"{strat}_l_s_over_R_std"] = (
                statistics.stdev(vals) if len(vals) > 1 else (0.0 if vals else None)
            )
            rec[f"{strat}_first_order_l_s_over_R"] = statistics.fmean(fo) if fo else None
        a, b = rec["optimal_l_s_over_R_mean"], rec["baseline_l_s_over_R_mean"]
        rec["baseline_better"] = None if a is None or b is None else b > a
        fa, fb = rec["optimal_first_order_l_s_over_R"], rec["baseline_first_order_l_s_over_R"]
        rec["first_order_baseline_better"] = None if fa is None or fb is None else fb > fa
        out.append(rec)
    return out


def plot(table: list[dict[str, Any]], out_dir: Path, model: str) -> list[str]:
    """Grouped bars of l_s / R per configuration, one panel per reading (cf. paper Fig. 9)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    readings = [rd for rd in READINGS if any(t["reading"] == rd for t in table)]
    if not readings:
        return []
    fig, axes = plt.subplots(1, len(readings), figsize=(6.0 * len(readings), 4.0), squeeze=False)
    for ax, rd in zip(axes[0], readings, strict=True):
        rows = [t for t in table if t["reading"] == rd]
        x = np.arange(len(rows))
        w = 0.38
        for i, strat in enumerate(STRATEGIES):
            mean = [t[f"{strat}_l_s_over_R_mean"] or 0.0 for t in rows]
            std = [t[f"{strat}_l_s_over_R_std"] or 0.0 for t in rows]
            ax.bar(x + (i - 0.5) * w, mean, w, yerr=std, capsize=2, label=f"{strat} ({model})")
            if model != "point":
                fo = [t[f"{strat}_first_order_l_s_over_R"] or math.nan for t in rows]
                ax.plot(x + (i - 0.5) * w, fo, "k_", ms=14, mew=2, label="first order" if i == 0 else None)
        ax.set_xticks(x, [t["config"] for t in rows])
        ax.set_ylabel("l_s / R")
        title = "defender first reaches the base" if rd == "defender_base" else "capture"
        ax.set_title(f"l_s at: {title}")
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Comparative study of baseline and optimal strategy (cf. paper Fig. 9)")
    fig.tight_layout()
    path = out_dir / "ls_over_R_bars.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path.name]
