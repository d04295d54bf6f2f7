"""End to end: simulated videos with known breathing through ``rrmon analyze``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rrmon.breathing.aggregate import RATED, STATUSES
from rrmon.config import Modality
from rrmon.session.analysis import Request, analyze

CONTRACT = {
    "status",
    "rr_bpm",
    "valid_window_fraction",
    "modality",
    "modality_reason",
    "platform",
    "duration_s",
    "fps",
    "roi",
    "pose",
    "windows",
    "timing",
    "version",
}
WINDOW_KEYS = {
    "start_s",
    "end_s",
    "accepted",
    "rr_bpm",
    "sqi",
    "spectral_flatness",
    "peak_prominence",
    "autocorr",
    "harmonic_correction",
}


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rrmon", *args], capture_output=True, text=True, timeout=600
    )


def test_steady_breathing_rate_within_one_bpm(steady_video, tmp_path):
    path, truth = steady_video
    out = tmp_path / "out"
    proc = run_cli("analyze", str(path), "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "report.json").read_text())
    assert report.keys() >= CONTRACT
    assert report["status"] == "ok"
    assert abs(report["rr_bpm"] - truth["truth"]["expected_rr_bpm"]) <= 1.0
    assert report["windows"] and all(w.keys() >= WINDOW_KEYS for w in report["windows"])
    assert report["pose"]["model"] == "yolo11n-pose.onnx"
    for name in ("windows.csv", "signals.png", "roi.png"):
        assert (out / name).stat().st_size > 0
    assert "RR:" in proc.stdout and "report.json" in proc.stdout


def test_breath_hold_windows_are_rejected(protocol_video):
    path, truth = protocol_video
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}))
    # its phases breathe at different rates, so the session's rate may be uncertain
    assert report["status"] in RATED
    inside = [w for w in report["windows"] if w["start_s"] >= 30.0 and w["end_s"] <= 50.0]
    assert inside, "the protocol video must have windows inside the hold"
    assert not any(w["accepted"] for w in inside)
    normal = [w for w in report["windows"] if w["end_s"] <= 30.0]
    assert all(w["accepted"] for w in normal)
    per_second = truth["truth"]["rate_bpm"]
    for w in normal:
        true = per_second[int(w["start_s"]) : int(w["end_s"])]
        assert abs(w["rr_bpm"] - sum(true) / len(true)) <= 1.0, w


def test_no_person_gives_no_person(empty_scene_video):
    report, _ = analyze(Request(inputs={Modality.RGB: str(empty_scene_video)}))
    assert report["status"] == "no_person"
    assert report["rr_bpm"] is None
    assert report["failure_stage"] == "pose_detection"
    assert report["status"] in STATUSES


def test_fixed_roi_skips_pose(steady_video):
    path, truth = steady_video
    roi = tuple(float(v) for v in truth["geometry"]["chest_box"])  # pixels
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}, roi=roi))
    assert report["pose"]["model"] == "fixed ROI"
    assert report["pose"]["detections"] == 0
    assert report["roi"]["box"] == truth["geometry"]["chest_box"]
    assert abs(report["rr_bpm"] - truth["truth"]["expected_rr_bpm"]) <= 1.0


def test_real_webcam_video_if_available():
    video = Path(__file__).resolve().parents[2] / "shared/data/real/webcam_person_20fps.avi"
    if not video.exists():
        import pytest

        pytest.skip("../shared/data/real is not available")
    report, _ = analyze(Request(inputs={Modality.RGB: str(video)}))
    assert report["status"] in RATED  # ok, or uncertain where its windows' rates spread
    assert abs(report["rr_bpm"] - 17.0) <= 1.0
    assert "left_hip" not in report["roi"]["keypoints_used"]


def test_several_cameras_choose_by_brightness(tmp_path):
    """A dark scene on SPOT: the RGB camera's B ≤ 60 selects NIR (paper §III-A)."""
    from rrmon.simulate import Scenario, simulate_multi

    scene = Scenario(
        environment="indoor-dark",
        duration_s=20.0,
        resolution=(320, 180),
        fps=10.0,
        seed=4,
        breathing="steady:15",
    )
    paths = simulate_multi(scene, ["rgb", "nir", "thermal"], tmp_path)
    out = tmp_path / "o"
    proc = run_cli(
        "analyze",
        "--platform",
        "spot",
        "--rgb",
        str(paths[Modality.RGB]),
        "--nir",
        str(paths[Modality.NIR]),
        "--thermal",
        str(paths[Modality.THERMAL]),
        "--json",
        str(out / "r.json"),
        "-q",
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "r.json").read_text())
    assert report["modality"] == "nir"
    assert "B=" in report["modality_reason"] and "(dim): nir" in report["modality_reason"]
    assert report["input"] == str(paths[Modality.NIR])
