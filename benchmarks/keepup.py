"""Keeping up (issue 34): ``rrmon monitor --realtime`` on a recording with CPU burners
beside it, as on a robot computer whose cores navigation and perception share.

The replay releases each frame at its own time, as a live camera would
(``rrmon.sources.multi.Pacer``); where the analysis falls behind it drops frames rather
than lagging. For every window update this measures its *lag*: the wall time of the
update (its JSONL ``time``) minus the wall time at which the window's end was due, the
replay's first frame taken as released when the command had started (so the lag
includes the start-up's share only for the first windows). Reported per run: updates,
the median and largest lag, the frames dropped to keep up (the report's warnings), and
the session's rate. With ``--burners 0`` beside the same run's ``--burners N``, and with
``--baseline DIR`` the previous release (a checkout, run with ``PYTHONPATH=DIR/src``)
under the same burners.

    python benchmarks/keepup.py VIDEO [--burners 2] [--baseline DIR]
        [--out benchmarks/results/keepup.md]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "keepup.md"


def burn(stop: mp.synchronize.Event) -> None:  # type: ignore[name-defined]
    """One core's worth of other load."""
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1


def run(video: Path, burners: int, tree: Path = ROOT) -> dict:
    """One ``rrmon monitor --realtime`` of ``video`` (``tree``'s) with ``burners`` busy
    processes."""
    stop = mp.Event()
    procs = [mp.Process(target=burn, args=(stop,), daemon=True) for _ in range(burners)]
    for p in procs:
        p.start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            jsonl, report = Path(tmp) / "u.jsonl", Path(tmp) / "r.json"
            cmd = [sys.executable, "-m", "rrmon", "monitor", str(video), "--realtime", "-q"]
            cmd += ["--jsonl", str(jsonl), "--json", str(report)]
            t0 = time.time()
            env = os.environ | {"PYTHONPATH": str(tree / "src")}
            subprocess.run(cmd, check=True, capture_output=True, timeout=3600, env=env)
            updates = [json.loads(x) for x in jsonl.read_text().splitlines()]
            r = json.loads(report.read_text())
    finally:
        stop.set()
        for p in procs:
            p.join()
    windows = [u for u in updates if u.get("kind") == "window"]
    first = min(datetime.fromisoformat(u["time"]).timestamp() - u["t_s"] for u in windows)
    lags = [datetime.fromisoformat(u["time"]).timestamp() - u["t_s"] - first for u in windows]
    dropped = sum(
        int(m.group(1))
        for w in r["warnings"]
        for m in [re.search(r"(\d+) frame\(s\) of \w+ dropped to keep up", w)]
        if m
    )
    return {
        "tree": "this" if tree == ROOT else tree.name,
        "burners": burners,
        "updates": len(windows),
        "lag_median_s": statistics.median(lags) if lags else None,
        "lag_max_s": max(lags) if lags else None,
        "lag_last_s": lags[-1] if lags else None,
        "frames": r.get("frames"),
        "dropped": dropped,
        "rr_bpm": r["rr_bpm"],
        "status": r["status"],
        "start_s": first - t0,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("--burners", type=int, default=2)
    ap.add_argument("--baseline", type=Path, help="checkout of the previous release")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    rows = [run(args.video, 0), run(args.video, args.burners)]
    if args.baseline is not None:
        rows.append(run(args.video, args.burners, args.baseline))
    head = ["tree", "burners", "updates", "lag median s", "lag max s", "last lag s"]
    head += ["frames analysed"]
    head += ["frames dropped", "RR", "status"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for r in rows:
        lines.append(
            f"| {r['tree']} | {r['burners']} | {r['updates']} | {r['lag_median_s']:.2f} "
            f"| {r['lag_max_s']:.2f} "
            f"| {r['lag_last_s']:.2f} | {r['frames']} | {r['dropped']} | {r['rr_bpm']} "
            f"| {r['status']} |"
        )
    rev = subprocess.run(
        ["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True, text=True
    ).stdout.strip()
    text = (
        f"# Keeping up (`benchmarks/keepup.py`, issue 34)\n\n- tree `{rev}`; {os.cpu_count()} "
        f"cores; {time.strftime('%Y-%m-%d %H:%M')}; video `{args.video.name}`; load average "
        f"(1 min) at the end {os.getloadavg()[0]:.1f}\n- lag: an update's wall time minus when "
        "its window's end was due (the earliest update's offset taken as the replay's start)"
        "\n\n" + "\n".join(lines) + "\n"
    )
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
