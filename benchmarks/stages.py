"""Speed with everything on (issue 34): the whole command against decode alone, the
previous release beside this tree, and each stage's share, in one run.

For every video, alternating so that both trees see the same machine state, ``--reps``
times each (the fastest kept):

* *decode*: every frame through ``FileSource`` (the product's decoder settings, its own
  thread), frames dropped — ``benchmarks/throughput.py``'s ``decode_only``;
* *command*: the whole ``rrmon analyze VIDEO --json …`` process of this tree and of the
  baseline tree (``--baseline DIR``: a checkout of the previous release, run with
  ``PYTHONPATH=DIR/src``), wall and CPU seconds (user + system, every thread), peak RSS;
* *stages*: one ``cProfile`` run of ``analyze()`` on this tree; each stage is the
  cumulative time of the functions that implement it (``STAGES``), in the main thread
  (decoding runs in its own thread: what the main thread waits for it is *decode wait*).

Ratios are against the decode time measured in the same run. The machine is shared: wall
times stretch with its load (reported), CPU seconds much less, so both are given.

    python benchmarks/stages.py VIDEO [VIDEO ...] --baseline /tmp/prev [--reps 2]
        [--out benchmarks/results/stages.md]
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the environment as the user gave it: importing rrmon (below) sets its BLAS default in
# os.environ, which the baseline's commands must not inherit
_UNSET = [v for v in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS") if v not in os.environ]
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from throughput import _wait, decode_only  # noqa: E402  (the same measurements)

DEFAULT_OUT = ROOT / "benchmarks" / "results" / "stages.md"

# stage -> the functions (module path suffix, qualified name) whose cumulative time it is
STAGES: dict[str, tuple[tuple[str, str], ...]] = {
    "decode wait": (("rrmon/workers.py", "next_item"),),
    "pose": (("rrmon/pose/tracker.py", "Tracker.observe"),),
    "ego-motion": (("rrmon/engine.py", "Engine._egomotion"),),
    "torso + registration": (("rrmon/engine.py", "Engine._follow"),),
    "block extraction": (("rrmon/pose/subject.py", "Subject.sample"),),
    "colour conversion": (("rrmon/frames.py", "YuvFrame.rgb"),),
    "heart rate": (
        ("rrmon/pulse/skin.py", "measure_skin"),
        ("rrmon/pulse/window.py", "pulse_windows"),
    ),
    "windows": (("rrmon/engine.py", "Engine._due_windows"),),
    "outputs": (("rrmon/outputs/report.py", "build_report"),),
}

CHILD = r"""
import cProfile, json, sys
from rrmon.session.analysis import Request, analyze
from rrmon.config import Modality
req = Request(inputs={Modality.RGB: sys.argv[1]}, modality="auto")
prof = cProfile.Profile()
prof.enable()
report, _ = analyze(req)
prof.disable()
prof.dump_stats(sys.argv[2])
print("RESULT " + json.dumps({"rr_bpm": report["rr_bpm"], "timing": report["timing"]}))
"""


def stage_times(stats_path: Path) -> dict[str, float]:
    """Each stage's cumulative seconds from a ``cProfile`` dump (``STAGES``)."""
    stats = pstats.Stats(str(stats_path)).stats  # type: ignore[attr-defined]
    out: dict[str, float] = {}
    for stage, funcs in STAGES.items():
        total = 0.0
        for (file, _line, name), (_cc, _nc, _tt, ct, _callers) in stats.items():
            if any(file.endswith(suffix) and fn.endswith(name) for suffix, fn in funcs):
                total += ct
        out[stage] = total
    return out


def command(tree: Path, video: Path) -> dict:
    """One whole ``rrmon analyze`` of ``tree``: wall, CPU, peak RSS, its rate and timing."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "r.json"
        env_path = str(tree / "src")
        unset = [a for v in _UNSET for a in ("-u", v)]
        cmd = ["env", *unset, f"PYTHONPATH={env_path}", sys.executable, "-m", "rrmon", "analyze"]
        cmd += [str(video), "--json", str(report), "-q"]
        wall, rss, _out, code, cpu = _wait(cmd)
        if code:
            raise SystemExit(f"{tree}: rrmon analyze {video} exited {code}")
        r = json.loads(report.read_text())
    return {"wall": wall, "cpu": cpu, "rss": rss, "rr": r["rr_bpm"], "hr": r.get("hr_bpm")}


def profile(video: Path) -> tuple[dict[str, float], dict]:
    """This tree's stage times (one ``cProfile`` run of ``analyze()``) and its timing."""
    with tempfile.TemporaryDirectory() as tmp:
        dump = Path(tmp) / "prof"
        env = os.environ | {"PYTHONPATH": str(ROOT / "src")}
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, str(video), str(dump)],
            capture_output=True, text=True, env=env, check=True,
        )  # fmt: skip
        line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
        return stage_times(dump), json.loads(line[7:])


def measure(video: Path, baseline: Path, reps: int) -> dict:
    """Every figure of one video's rows, the fastest of ``reps`` alternating runs."""
    best: dict[str, dict] = {}
    decode = None
    for _ in range(reps):
        d = decode_only(video)
        decode = d if decode is None or d[0] < decode[0] else decode
        for name, tree in (("baseline", baseline), ("this", ROOT)):
            run = command(tree, video)
            if name not in best or run["wall"] < best[name]["wall"]:
                best[name] = run
    assert decode is not None
    stages, result = profile(video)
    return {
        "video": video.name,
        "video_s": decode[2],
        "decode_s": decode[0],
        "decode_cpu": decode[3],
        **best,
        "stages": stages,
        "profiled_wall": result["timing"]["wall_s"],
    }


def tables(rows: list[dict]) -> str:
    """The command table and the stage table, as markdown."""
    cols = ["video", "video s", "tree", "command s", "÷ decode", "RT×", "CPU s"]
    cols += ["CPU ÷ decode CPU", "peak RSS MiB", "RR", "HR"]
    lines = ["| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"]
    for r in rows:
        lines.append(
            f"| {r['video']} | {r['video_s']:.0f} | decode alone | {r['decode_s']:.2f} | 1.00 | "
            f"{r['video_s'] / r['decode_s']:.1f} | {r['decode_cpu']:.1f} | 1.00 | — | — | — |"
        )
        for name in ("baseline", "this"):
            c = r[name]
            lines.append(
                f"| {r['video']} | {r['video_s']:.0f} | {name} | {c['wall']:.2f} | "
                f"{c['wall'] / r['decode_s']:.2f} | {r['video_s'] / c['wall']:.1f} | "
                f"{c['cpu']:.1f} | {c['cpu'] / r['decode_cpu']:.2f} | {c['rss'] / 2**20:.0f} | "
                f"{c['rr']} | {c['hr']} |"
            )
    lines += ["", "| video | " + " | ".join(STAGES) + " | analyze() wall s |"]
    lines.append("|---|" + "---|" * (len(STAGES) + 1))
    for r in rows:
        cells = [f"{r['stages'][s]:.2f}" for s in STAGES]
        lines.append(f"| {r['video']} | " + " | ".join(cells) + f" | {r['profiled_wall']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("videos", nargs="+", type=Path)
    ap.add_argument("--baseline", type=Path, required=True, help="checkout of the previous release")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    started, load = time.time(), [os.getloadavg()[0]]
    rows = []
    for v in args.videos:
        rows.append(measure(v, args.baseline, args.reps))
        load.append(os.getloadavg()[0])
        print(json.dumps(rows[-1], default=str), flush=True)
    rev = subprocess.run(
        ["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True, text=True
    ).stdout.strip()
    base = subprocess.run(
        ["git", "-C", str(args.baseline), "describe", "--always", "--dirty"],
        capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    text = tables(rows)
    head = (
        f"# Speed with everything on (`benchmarks/stages.py`, issue 34)\n\n"
        f"- this tree `{rev}`, baseline `{base}`; {os.cpu_count()} cores; "
        f"{time.strftime('%Y-%m-%d %H:%M')}, run took {time.time() - started:.0f} s; "
        f"load average (1 min) before and after each video: "
        + ", ".join(f"{x:.1f}" for x in load)
        + f"\n- fastest of {args.reps} alternating runs per tree; stages from one cProfile run "
        "of `analyze()` on this tree (cumulative seconds in the main thread, profiler "
        "overhead included; decoding runs in its own thread, *decode wait* is what the "
        "main thread waited for it)\n\n"
    )
    args.out.write_text(head + text + "\n")
    print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
