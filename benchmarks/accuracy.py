"""Accuracy of rrmon against two baselines on simulated videos with known breathing.

    python benchmarks/accuracy.py [--quick] [--out benchmarks/results/accuracy.md]

Generates a grid with the simulator (paper protocol over modality × distance × pose,
plus steady rates over 8–32 BPM; videos cached in ``benchmarks/.cache``), runs rrmon's
analysis on each (the same ``rrmon.analysis.analyze`` that ``rrmon analyze`` calls) and,
in the same run and on the same chest ROI:

* baseline 1: mean of the whole ROI, band-pass, FFT peak (no SQI);
* baseline 2: dense optical flow (OpenCV Farnebäck), mean vertical motion in the ROI,
  band-pass, spectral peak;
* ablations: rrmon with the paper's SQI as written (single strongest signal, no coverage
  gate), and rrmon with the background common mode removed (``background_components:
  1``, off by default), to show what each departure documented in the README changes.

Writes a Markdown report with the commit and machine. Numbers are measured, never
edited by hand; rrmon is also judged on recordings this generator never made.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import av
import cv2
import numpy as np

from rrmon.analysis import Request, analyze
from rrmon.config import Modality
from rrmon.filtering import bandpass
from rrmon.rate import fft_rate

ROOT = Path(__file__).resolve().parent
CACHE = ROOT / ".cache" / "accuracy"
PAPER_ONLY = {"sqi": {"spectrum": "top1", "min_coverage": 0.0}}
BACKGROUND = {"signal": {"background_components": 1}}
ENV = {
    "rgb": "indoor-lit",
    "nir": "indoor-dark",
    "thermal": "indoor-dark",
    "lowlight": "outdoor-dark",
}
PLATFORM = {"rgb": "spot", "nir": "spot", "thermal": "spot", "lowlight": "vision60"}
BAND = (8.0, 35.0)


def grid(quick: bool) -> list[dict]:
    """The sessions: paper protocol per modality × distance × pose, and steady rates."""
    cells = []
    distances = {
        "rgb": (2, 4, 6, 8),
        "nir": (2, 4, 6, 8),
        "thermal": (2, 4),
        "lowlight": (2, 4, 6, 8),
    }
    poses = ("standing", "seated", "lying")
    if quick:
        distances = {"rgb": (2,), "thermal": (2,)}
        poses = ("standing",)
    seed = 1000
    for mod, ds in distances.items():
        for d in ds:
            for pose in poses:
                seed += 1
                cells.append(
                    dict(
                        modality=mod,
                        distance_m=float(d),
                        pose=pose,
                        breathing="paper",
                        duration_s=70.0,
                        seed=seed,
                    )
                )
    rates = (8, 12, 16, 20, 24, 28, 32) if not quick else (12, 24)
    for rate in rates:
        seed += 1
        cells.append(
            dict(
                modality="rgb",
                distance_m=3.0,
                pose="seated",
                breathing=f"steady:{rate}",
                duration_s=45.0,
                seed=seed,
            )
        )
    return cells


def video_for(cell: dict) -> tuple[Path, dict]:
    """Simulate (or reuse) the cell's video; returns it and its sidecar truth."""
    from rrmon.simulate import Scenario, simulate

    mod = cell["modality"]
    name = f"{mod}_{cell['distance_m']:g}m_{cell['pose']}_{cell['breathing'].replace(':', '')}"
    path = CACHE / f"{name}_s{cell['seed']}.mp4"
    side = path.with_suffix(".json")
    if not side.exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        res = None if mod == "thermal" else (640, 360)
        fps = None if mod == "thermal" else 15.0
        simulate(
            Scenario(
                modality=Modality(mod),
                environment=ENV[mod],
                resolution=res,
                fps=fps,
                **{k: v for k, v in cell.items() if k != "modality"},
            ),
            path,
        )
    return path, json.loads(side.read_text())


def roi_gray_frames(path: Path, box: list[int]):
    """(t, gray ROI crop) for every frame of ``path``."""
    x0, y0, x1, y1 = box
    with av.open(str(path)) as c:
        for f in c.decode(c.streams.video[0]):
            yield float(f.time), f.to_ndarray(format="gray")[y0:y1, x0:x1]


def baselines(path: Path, box: list[int], t_skip: float) -> dict[str, float | None]:
    """Whole-ROI mean FFT peak and Farnebäck vertical-flow peak, over the recording."""
    ts, means, flows = [], [], []
    prev = None
    for t, crop in roi_gray_frames(path, box):
        if t < t_skip:
            prev = crop
            continue
        ts.append(t)
        means.append(float(crop.mean()))
        if prev is not None:
            flow = cv2.calcOpticalFlowFarneback(prev, crop, None, 0.5, 3, 15, 3, 5, 1.2, 0)
            flows.append(float(flow[..., 1].mean()))
        else:
            flows.append(0.0)
        prev = crop
    if len(ts) < 32:
        return {"roi_mean": None, "optical_flow": None}
    fs = 1.0 / float(np.median(np.diff(ts)))
    motion = np.cumsum(flows)  # flow is velocity per frame; breathing is displacement
    out = {}
    for name, x in (("roi_mean", np.asarray(means)), ("optical_flow", motion)):
        y = bandpass(x, fs, BAND, 5)
        out[name] = fft_rate(y, fs, BAND, 8192)
    return out


def window_truth(w: dict, truth: dict) -> tuple[str, float | None]:
    """Majority phase of a window and its mean true rate over the breathing seconds."""
    phase, rate = truth["truth"]["phase"], truth["truth"]["rate_bpm"]
    s, e = int(w["start_s"]), int(np.ceil(w["end_s"]))
    ph, n = Counter(phase[s:e]).most_common(1)[0]
    label = ph if n > (e - s) / 2 else "mixed"
    breathing = [r for r in rate[s:e] if r > 0]
    return label, (float(np.mean(breathing)) if breathing else None)


def run(quick: bool) -> list[dict]:
    rows = []
    cells = grid(quick)
    for i, cell in enumerate(cells, 1):
        t0 = time.perf_counter()
        path, truth = video_for(cell)
        req = Request(
            inputs={Modality(cell["modality"]): str(path)},
            modality=cell["modality"],
            platform=PLATFORM[cell["modality"]],
        )
        report, _ = analyze(req)
        paper, _ = analyze(Request(**{**req.__dict__, "overrides": PAPER_ONLY}))
        bg, _ = analyze(Request(**{**req.__dict__, "overrides": BACKGROUND}))
        base = (
            baselines(path, report["roi"]["box"], report["windows"][0]["start_s"])
            if report["roi"]["box"] and report["windows"]
            else {"roi_mean": None, "optical_flow": None}
        )
        windows = []
        for w in report["windows"]:
            phase, true_rate = window_truth(w, truth)
            windows.append({**w, "phase": phase, "true_bpm": true_rate})
        paper_acc = [(window_truth(w, truth)[0], w["accepted"]) for w in paper["windows"]]
        bg_windows = []
        for w in bg["windows"]:
            phase, true_rate = window_truth(w, truth)
            bg_windows.append({**w, "phase": phase, "true_bpm": true_rate})
        rows.append(
            {
                **cell,
                "video": path.name,
                "expected": truth["truth"]["expected_rr_bpm"],
                "status": report["status"],
                "rr": report["rr_bpm"],
                "paper_rr": paper["rr_bpm"],
                "background_rr": bg["rr_bpm"],
                "valid": report["valid_window_fraction"],
                "windows": windows,
                "paper_windows": paper_acc,
                "background_windows": bg_windows,
                **base,
            }
        )
        print(
            f"[{i}/{len(cells)}] {path.name}: rrmon {report['rr_bpm']} paper-SQI "
            f"{paper['rr_bpm']} roi-mean {base['roi_mean']} flow {base['optical_flow']} "
            f"truth {truth['truth']['expected_rr_bpm']} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return rows


def _err(est: float | None, true: float) -> float | None:
    return None if est is None else abs(est - true)


def _fmt(v: float | None, nd: int = 2) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def commit_id() -> str:
    """The commit the benchmark runs, marked ``+dirty`` with uncommitted changes."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(
        [*git, "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True
    ).stdout.strip()
    return head.stdout.strip() + ("+dirty" if dirty else "")


def summarize(rows: list[dict], commit: str) -> str:
    def mae(key: str, sel=lambda r: True) -> tuple[float | None, float | None, int, int]:
        errs = [_err(r[key], r["expected"]) for r in rows if sel(r)]
        got = [e for e in errs if e is not None]
        if not got:
            return None, None, 0, len(errs)
        return float(np.mean(got)), float(np.mean([e <= 2 for e in got])), len(got), len(errs)

    lines = [
        "# Accuracy on simulated videos",
        "",
        f"Command: `python benchmarks/accuracy.py`; commit `{commit}`; "
        f"{platform.processor() or platform.machine()}, {platform.system()}, "
        f"Python {platform.python_version()}; {len(rows)} videos.",
        "",
        "Truth is the simulator's sidecar. The final-RR truth is `expected_rr_bpm` (median "
        "true rate over the breathing seconds; for the protocol that is the normal phase). "
        "Estimates that report no rate count as missing, not as errors.",
        "",
        "## Final RR per method (all videos)",
        "",
        "| method | MAE (BPM) | within ±2 BPM | videos with a rate |",
        "|---|---|---|---|",
    ]
    for key, label in (
        ("rr", "rrmon"),
        ("paper_rr", "rrmon, paper SQI as written"),
        ("roi_mean", "baseline: ROI mean + FFT"),
        ("optical_flow", "baseline: Farnebäck flow + FFT"),
    ):
        m, share, n, tot = mae(key)
        pct = _fmt(None if share is None else 100 * share, 0)
        lines.append(f"| {label} | {_fmt(m)} | {pct} % | {n}/{tot} |")
    steady = [r for r in rows if r["breathing"].startswith("steady")]
    if steady:
        lines += [
            "",
            "Steady-rate videos only (truth unambiguous):",
            "",
            "| method | MAE (BPM) | within ±2 BPM |",
            "|---|---|---|",
        ]
        for key, label in (("rr", "rrmon"), ("roi_mean", "ROI mean"), ("optical_flow", "flow")):
            m, share, _, _ = mae(key, lambda r: r["breathing"].startswith("steady"))
            lines.append(
                f"| {label} | {_fmt(m)} | {_fmt(None if share is None else 100 * share, 0)} % |"
            )
    # windows
    wins = [w for r in rows for w in r["windows"]]
    acc = [
        w
        for w in wins
        if w["accepted"] and w["true_bpm"] is not None and w["phase"] in ("normal", "deep")
    ]
    bg_acc = [
        w
        for r in rows
        for w in r.get("background_windows", [])
        if w["accepted"] and w["true_bpm"] is not None and w["phase"] in ("normal", "deep")
    ]
    hold = [w for w in wins if w["phase"] == "hold"]
    normal = [w for w in wins if w["phase"] == "normal"]
    p_hold = [a for r in rows for ph, a in r["paper_windows"] if ph == "hold"]
    p_norm = [a for r in rows for ph, a in r["paper_windows"] if ph == "normal"]
    lines += [
        "",
        "## Windows",
        "",
        f"- per-window MAE over accepted normal/deep windows: "
        f"{_fmt(np.mean([abs(w['rr_bpm'] - w['true_bpm']) for w in acc]) if acc else None)} BPM "
        f"({len(acc)} windows); with the background common mode removed: "
        f"{_fmt(np.mean([abs(w['rr_bpm'] - w['true_bpm']) for w in bg_acc]) if bg_acc else None)}"
        f" BPM ({len(bg_acc)} windows)",
        f"- breath-hold windows (more than half inside the hold) rejected: "
        f"{_fmt(100 * np.mean([not w['accepted'] for w in hold]) if hold else None, 1)} % "
        f"({len(hold)}); with the paper's SQI as written: "
        f"{_fmt(100 * np.mean([not a for a in p_hold]) if p_hold else None, 1)} %",
        f"- normal-phase windows accepted: "
        f"{_fmt(100 * np.mean([w['accepted'] for w in normal]) if normal else None, 1)} % "
        f"({len(normal)}); with the paper's SQI as written: "
        f"{_fmt(100 * np.mean(p_norm) if p_norm else None, 1)} %",
        "",
        "## Modality-specific SQI validity (paper Table VI layout; protocol videos)",
        "",
        "| Modality / Platform | 2m | 4m | 6m | 8m | Est. BPM | true BPM |",
        "|---|---|---|---|---|---|---|",
    ]
    proto = [r for r in rows if r["breathing"] == "paper"]
    for mod in ("rgb", "nir", "thermal", "lowlight"):
        sel = [r for r in proto if r["modality"] == mod]
        if not sel:
            continue
        cells = []
        for d in (2, 4, 6, 8):
            rs = [r for r in sel if r["distance_m"] == d]
            cells.append(_fmt(100 * np.mean([r["valid"] for r in rs]), 0) if rs else "–")
        est = [r["rr"] for r in sel if r["rr"] is not None]
        lines.append(
            f"| {mod.upper()} / {PLATFORM[mod]} | "
            + " | ".join(cells)
            + f" | {_fmt(float(np.median(est)) if est else None, 1)} | "
            f"{_fmt(float(np.median([r['expected'] for r in sel])), 1)} |"
        )
    lines += [
        "",
        "## Per video",
        "",
        "| video | status | valid % | rrmon | paper SQI | ROI mean | flow | truth |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['video']} | {r['status']} | {100 * r['valid']:.0f} | {_fmt(r['rr'], 1)} | "
            f"{_fmt(r['paper_rr'], 1)} | {_fmt(r['roi_mean'], 1)} | {_fmt(r['optical_flow'], 1)} "
            f"| {r['expected']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a handful of videos (smoke test)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "accuracy.md")
    args = ap.parse_args()
    commit = commit_id()  # taken before the run: the code that produced the numbers
    rows = run(args.quick)
    text = summarize(rows, commit)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    (args.out.with_suffix(".json")).write_text(json.dumps(rows, indent=1))
    print(text)


if __name__ == "__main__":
    sys.exit(main())
