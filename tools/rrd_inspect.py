"""Summarise a perimeter-mav Rerun recording: entities, rows per entity, time range, events.

    /work/venv/bin/python tools/rrd_inspect.py RECORDING.rrd [--events] [--json]

Reads the file with the SDK's own reader (``rr.chunk.RrdReader``, via perimeter_mav.telemetry.rrd_read).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from perimeter_mav.telemetry.rrd_read import read_rrd
from perimeter_mav.telemetry.viewer import RecorderError, check_rrd


def summary(path: str) -> dict:
    c = read_rrd(path)
    entities = {}
    for name, e in sorted(c.entities.items()):
        times = [r["sim_time"] for r in e.rows if r.get("sim_time") is not None]
        entities[name] = {
            "static": sorted(e.static),
            "rows": len(e.rows),
            "sim_time_s": [min(times), max(times)] if times else None,
        }
    events = (
        [
            {"sim_time_s": r.get("sim_time"), "text": (r.get("TextLog:text") or [""])[0]}
            for r in c.entities.get("events", None).rows
        ]
        if "events" in c.entities
        else []
    )
    return {
        "application_id": c.application_id,
        "blueprints": c.blueprints,
        "entities": entities,
        "events": events,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Summarise a perimeter-mav .rrd recording.")
    ap.add_argument("rrd")
    ap.add_argument("--events", action="store_true", help="print the event log")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = ap.parse_args(argv)
    try:
        check_rrd(args.rrd)
        s = summary(args.rrd)
    except (RecorderError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    print(f"{args.rrd}: application {s['application_id']}, {s['blueprints']} blueprint(s)")
    print(f"{'entity':42s} {'rows':>6s}  sim_time (s)        static components")
    for name, e in s["entities"].items():
        span = "" if e["sim_time_s"] is None else f"{e['sim_time_s'][0]:8.3f} .. {e['sim_time_s'][1]:8.3f}"
        print(f"{name:42s} {e['rows']:6d}  {span:19s} {', '.join(e['static'])[:60]}")
    if args.events:
        for ev in s["events"]:
            print(f"{ev['sim_time_s']:9.3f} s  {ev['text']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
