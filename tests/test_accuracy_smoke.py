"""Smoke test of benchmarks/accuracy.py on one small simulated video."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from rrmon.analysis import Request, analyze
from rrmon.config import Modality

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "accuracy.py"


def load_benchmark():
    spec = importlib.util.spec_from_file_location("accuracy_benchmark", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_accuracy_pipeline_on_one_video(steady_video):
    bench = load_benchmark()
    path, truth = steady_video
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}))
    base = bench.baselines(path, report["roi"]["box"], report["windows"][0]["start_s"])
    expected = truth["truth"]["expected_rr_bpm"]
    for name in ("roi_mean", "optical_flow"):
        assert base[name] is not None and 8.0 <= base[name] <= 35.0
    assert abs(base["optical_flow"] - expected) < 2.0  # flow sees the torso's motion
    windows = []
    for w in report["windows"]:
        phase, true_rate = bench.window_truth(w, truth)
        windows.append({**w, "phase": phase, "true_bpm": true_rate})
    row = {
        "modality": "rgb",
        "distance_m": 2.0,
        "pose": "standing",
        "breathing": "steady:15",
        "video": path.name,
        "expected": expected,
        "status": report["status"],
        "rr": report["rr_bpm"],
        "paper_rr": report["rr_bpm"],
        "valid": report["valid_window_fraction"],
        "windows": windows,
        "paper_windows": [(w["phase"], w["accepted"]) for w in windows],
        **base,
    }
    text = bench.summarize([row], bench.commit_id())
    assert "| rrmon |" in text and "baseline: Farnebäck flow" in text
    assert path.name in text
