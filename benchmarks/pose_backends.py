"""Pose runtimes on the CPU: ONNX Runtime against OpenCV DNN, with ultralytics for reference.

    python benchmarks/pose_backends.py [--repeat 15] [--out benchmarks/results/pose_backends.md]

Each configuration runs in a fresh process, on the same ONNX export of the bundled
YOLO11n-pose (``rrmon.pose.export``) and the same pre/post-processing
(``rrmon.pose.onnx_backend``); only the runtime and its thread count differ. Measured:

* *import + load*: importing the runtime and loading the model (seconds);
* *first*: the first detection (the runtime allocates there);
* *latency*: median and best of ``--repeat`` detections (letterbox, inference, NMS,
  mapping back) on a 1920×1080 frame (a 384×640 network input at ``imgsz`` 640) and on
  a 640×640 one (the full square);
* *RSS*: peak resident memory of the process (``ru_maxrss``) before the runtime import
  and at the end.

The ultralytics/torch backend, what the CPU path replaced, is measured the same way.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "pose_backends.md"

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
import cv2
import numpy as np
from rrmon.pose.export import ensure_onnx

from rrmon.simulate.person import PHOTOS as ASSETS

runtime, threads, repeat = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
onnx = ensure_onnx(None)
t0 = time.perf_counter()
if runtime == "ultralytics":
    import torch
    torch.set_num_threads(threads)
    from rrmon.pose.ultralytics_backend import UltralyticsPose
    from rrmon.pose.weights import bundled_weights
    pose = UltralyticsPose(str(bundled_weights()), device="cpu")
else:
    from rrmon.pose.onnx_backend import OnnxPose
    if runtime == "opencv":
        cv2.setNumThreads(threads)
    pose = OnnxPose(onnx, runtime=runtime, threads=threads)
load = time.perf_counter() - t0
photo = cv2.cvtColor(cv2.imread(str(ASSETS / "zidane.jpg")), cv2.COLOR_BGR2RGB)
frames = {"1920x1080": cv2.resize(photo, (1920, 1080)), "640x640": cv2.resize(photo, (640, 640))}
t0 = time.perf_counter()
people = pose.detect(frames["1920x1080"])
first = time.perf_counter() - t0
out = {"load_s": load, "first_s": first, "people": len(people)}
for name, img in frames.items():
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        pose.detect(img)
        ts.append(time.perf_counter() - t0)
    out[name] = {"median_ms": 1000 * float(np.median(ts)), "best_ms": 1000 * min(ts)}
out["rss0_mib"] = rss0 / 1024
out["rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
out["torch"] = "torch" in sys.modules
print("RESULT " + json.dumps(out))
"""

CONFIGS = (
    ("onnxruntime", 1),
    ("onnxruntime", 2),
    ("opencv", 1),
    ("opencv", 2),
    ("ultralytics", 1),
    ("ultralytics", 2),
)


def measure(runtime: str, threads: int, repeat: int) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, runtime, str(threads), str(repeat)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "YOLO_OFFLINE": "1", "YOLO_VERBOSE": "False"},
    )
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if line is None:
        raise SystemExit(f"{runtime} failed:\n{proc.stderr[-2000:]}")
    return {"runtime": runtime, "threads": threads, **json.loads(line[7:])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    from rrmon.pose.export import ensure_onnx

    ensure_onnx(None)
    load = [os.getloadavg()[0]]
    rows = []
    for runtime, threads in CONFIGS:
        rows.append(measure(runtime, threads, args.repeat))
        print(rows[-1], flush=True)
    load.append(os.getloadavg()[0])
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    lines = [
        "# Pose runtimes on the CPU (`benchmarks/pose_backends.py`)",
        "",
        f"- commit `{head}`, {time.strftime('%Y-%m-%d %H:%M')}; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; load average (1 min) before and after: "
        + ", ".join(f"{x:.1f}" for x in load),
        f"- YOLO11n-pose, `imgsz` 640; {args.repeat} detections per image size; each row a "
        "fresh process. Ratios are against ONNX Runtime with the same thread count, "
        "measured in the same run.",
        "",
        "| runtime | threads | import + load s | first s | 1080p frame ms (median / best) "
        "| ÷ ORT | 640×640 ms (median / best) | ÷ ORT | RSS MiB before → after | torch |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    ort = {r["threads"]: r for r in rows if r["runtime"] == "onnxruntime"}
    for r in rows:
        base = ort[r["threads"]]
        lines.append(
            f"| {r['runtime']} | {r['threads']} | {r['load_s']:.2f} | {r['first_s']:.2f} | "
            f"{r['1920x1080']['median_ms']:.0f} / {r['1920x1080']['best_ms']:.0f} | "
            f"{r['1920x1080']['median_ms'] / base['1920x1080']['median_ms']:.2f} | "
            f"{r['640x640']['median_ms']:.0f} / {r['640x640']['best_ms']:.0f} | "
            f"{r['640x640']['median_ms'] / base['640x640']['median_ms']:.2f} | "
            f"{r['rss0_mib']:.0f} → {r['rss_mib']:.0f} | {'yes' if r['torch'] else 'no'} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
