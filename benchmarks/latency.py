"""Live latency: how long after a window's end its update is out, and per-frame cost.

Replays a video at its own pace (``rrmon monitor --realtime``) through the same
``Monitor`` and engine as the command line, with pose detection on. For every update it
measures

* *latency*: wall time of the update minus the wall time at which the window's end was
  due (the replay maps source time onto the wall clock), so it includes waiting for the
  frame that completes the window (≤ one frame interval) and the window's analysis;
* *processing*: wall time of the update minus the release of that completing frame.

Windows whose completing frame also ran pose re-detection (every ``pose.redetect_s``)
are listed apart: the issue's target (< 200 ms on 2 cores) excludes them. Per-frame cost
is the time of ``Monitor.push`` on frames that neither re-detect nor close a window,
and the decoding time of the source.

    python benchmarks/latency.py [VIDEO] [--seconds 45] [--out benchmarks/results/latency.md]

Without VIDEO a 1280×720, 30 fps clip of ultralytics' ``zidane.jpg`` is made whose
torso region moves up and down at 15 BPM.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

from rrmon.config import Modality, load_profile
from rrmon.session.analysis import build_engine
from rrmon.session.live import Monitor
from rrmon.sources.file import FileSource
from rrmon.sources.multi import MultiSource, paced

RR_BPM = 15.0


def make_clip(path: Path, seconds: float, fps: int = 30) -> Path:
    """zidane.jpg with its torso rows shifted sinusoidally (2 px at 15 BPM), as H.264."""
    from rrmon.simulate.person import PHOTOS

    img = cv2.cvtColor(cv2.imread(str(PHOTOS / "zidane.jpg")), cv2.COLOR_BGR2RGB)
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    torso = np.exp(-(((ys - 0.62 * h) / (0.2 * h)) ** 2)).astype(np.float32)
    rng = np.random.default_rng(0)
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"crf": "18", "preset": "veryfast"}
        stream.codec_context.time_base = Fraction(1, fps)
        for k in range(int(seconds * fps)):
            shift = float(2.0 * np.sin(2 * np.pi * RR_BPM / 60.0 * k / fps))
            frame = cv2.remap(img, xs, ys - shift * torso, cv2.INTER_LINEAR)
            noisy = np.clip(frame + rng.normal(0, 1.0, frame.shape), 0, 255).astype(np.uint8)
            vf = av.VideoFrame.from_ndarray(noisy, format="rgb24")
            vf.pts = k
            out.mux(stream.encode(vf))
        out.mux(stream.encode())
    return path


def _ms(values: list[float], q: float | None = None) -> str:
    if not values:
        return "—"
    if q is None:
        return f"{1000 * statistics.median(values):.1f}"
    return f"{1000 * float(np.quantile(values, q)):.1f}"


def _detections(engine) -> int:
    return engine.subject.record.detections if engine.subject is not None else 0


def measure(video: Path) -> dict:
    """Replay ``video`` in real time; returns latencies and per-frame costs in seconds."""
    profile = load_profile("generic")
    monitor = Monitor(profile, lambda m: build_engine(profile, m, None), Modality.RGB, "bench")
    engine = monitor.segment.engine
    lat, proc, lat_pose, cost, cost_pose = [], [], [], [], []
    origin: float | None = None
    for modality, frame in paced(MultiSource({Modality.RGB: FileSource(video)})):
        released = time.monotonic()
        origin = released if origin is None else origin
        detections = _detections(engine)
        records = monitor.push(modality, frame)
        done = time.monotonic()
        redetected = _detections(engine) != detections
        if not records:
            (cost_pose if redetected else cost).append(done - released)
        for r in records:
            due = origin + r["window_end_s"]
            (lat_pose if redetected else lat).append(done - due)
            if not redetected:
                proc.append(done - released)
    decode = []
    t = time.perf_counter()
    for _f in FileSource(video):
        decode.append(time.perf_counter() - t)
        t = time.perf_counter()
    windows = monitor.segment.log.windows
    return {
        "latency": lat,
        "processing": proc,
        "latency_pose": lat_pose,
        "frame_cost": cost,
        "pose_cost": cost_pose,
        "decode": decode,
        "windows": len(windows),
        "accepted": sum(w.accepted for w in windows),
        "rr": [w.rr_bpm for w in windows if w.accepted],
        "detections": _detections(engine),
        "timing": engine.timer.summary(),
    }


def render(video: Path, res: dict) -> str:
    """The results as Markdown."""
    cpu = f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}"
    lat = res["latency"]
    rows = [
        ("update latency after window end (no re-detection)", lat),
        ("  of which processing after the completing frame", res["processing"]),
        ("update latency, window frame with pose re-detection", res["latency_pose"]),
        ("per-frame cost, ordinary frame (Monitor.push)", res["frame_cost"]),
        ("per-frame cost, pose re-detection frame", res["pose_cost"]),
        ("per-frame decode (PyAV, 720p H.264)", res["decode"]),
    ]
    lines = [
        "# Live latency (`benchmarks/latency.py`)",
        "",
        f"Input: `{video.name}`, replayed in real time; CPU only ({cpu}); pose YOLO11n at 640.",
        f"Windows: {res['windows']} ({res['accepted']} accepted, RR "
        f"{', '.join(f'{r:.1f}' for r in res['rr']) or '—'} BPM; truth {RR_BPM:g}); "
        f"pose runs: {res['detections']}.",
        "",
        "| quantity | n | median ms | p95 ms | max ms |",
        "|---|---|---|---|---|",
    ]
    for name, vals in rows:
        mx = f"{1000 * max(vals):.1f}" if vals else "—"
        lines.append(f"| {name} | {len(vals)} | {_ms(vals)} | {_ms(vals, 0.95)} | {mx} |")
    ok = bool(lat) and max(lat) < 0.2
    lines += [
        "",
        f"Target < 200 ms (excluding re-detection frames): {'met' if ok else 'NOT met'}.",
        "",
        f"Engine stage totals (s): `{res['timing']}`",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    """Command-line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", nargs="?", type=Path)
    ap.add_argument("--seconds", type=float, default=45.0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/latency.md"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        video = args.video or make_clip(Path(tmp) / "zidane_breathing.mp4", args.seconds)
        text = render(video, measure(video))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
