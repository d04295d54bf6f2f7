"""End to end: a subject lying 2 m from the robot, through the automatic path (issue 13).

No ``--roi``: pose with its detection passes, the chest ROI, the windows' SQI and rate.
Two lying subjects:

* the simulated standing subject of ``steady_video`` (2 m, 15 BPM) with every frame
  turned 90° counter-clockwise: a person lying head to the left, with the torso along
  the image's horizontal axis;
* the simulator's volumetric casualty on the ground, where the simulator has one
  (simulator version 2).
"""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np
import pytest
from conftest import write_video

from rrmon.breathing.aggregate import RATED
from rrmon.config import Modality
from rrmon.pose.passes import KNOWN_PASSES
from rrmon.session.analysis import Request, analyze


def turned_video(src: Path, dst: Path) -> Path:
    """``src`` with every frame turned 90° counter-clockwise (head to the left)."""
    with av.open(str(src)) as c:
        stream = c.streams.video[0]
        fps = float(stream.average_rate)
        frames = [
            cv2.rotate(f.to_ndarray(format="rgb24"), cv2.ROTATE_90_COUNTERCLOCKWISE)
            for f in c.decode(stream)
        ]
    return write_video(dst, np.stack(frames), fps=fps)


def test_a_turned_subject_at_2m_gives_its_rate(steady_video, tmp_path) -> None:
    path, truth = steady_video
    # frames turned as by a camera rolled 90°: the world's vertical, along which the chest
    # rises, is the image's horizontal. The motion signal measures vertical displacement
    # for an upright camera (a robot's is), and a rolled camera's postural sway can pass
    # the SQI in it, so the paper's intensity, which has no direction, is set here (a
    # known limit of signal.measure: auto, docs/method.md).
    intensity = {"signal": {"measure": "intensity"}}
    turned = str(turned_video(path, tmp_path / "t.mp4"))
    report, _ = analyze(Request(inputs={Modality.RGB: turned}, overrides=intensity))
    assert report["status"] in RATED, report["pose"]  # uncertain where few windows had a rate
    assert abs(report["rr_bpm"] - truth["truth"]["expected_rr_bpm"]) <= 1.0
    assert report["pose"]["pass"] in KNOWN_PASSES
    assert report["roi"]["keypoints_used"] and 0 < report["roi"]["confidence"] <= 1
    # the chest ROI lies where the turned chest is: (x, y) ↦ (y, w − x)
    x0, y0, x1, y1 = truth["geometry"]["chest_box"]
    width = truth["scenario"]["resolution"][0]
    cx, cy = (y0 + y1) / 2, width - (x0 + x1) / 2
    rx0, ry0, rx1, ry1 = report["roi"]["box"]
    assert rx0 - 10 <= cx <= rx1 + 10 and ry0 - 10 <= cy <= ry1 + 10


def test_a_simulated_casualty_lying_at_2m_gives_its_rate(tmp_path: Path) -> None:
    from rrmon.simulate import scenario

    if getattr(scenario, "SIMULATOR_VERSION", 1) < 2:
        pytest.skip("this simulator has no volumetric lying subject (version 2)")
    from rrmon.simulate import make_test_video

    path = tmp_path / "lying_2m.mp4"
    truth = make_test_video(
        path,
        rate_bpm=14.0,
        duration_s=30.0,
        fps=10.0,
        pose="lying",
        distance_m=2.0,
        orientation="supine",
        head="left",
        cover="none",
        seed=5,
    )
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}))
    assert report["status"] == "ok", report["pose"]
    assert abs(report["rr_bpm"] - truth["expected_rr_bpm"]) <= 1.0
    x0, y0, x1, y1 = report["roi"]["box"]
    bx0, by0, bx1, by1 = truth["geometry"]["box"]
    assert bx0 - 10 <= (x0 + x1) / 2 <= bx1 + 10 and by0 - 10 <= (y0 + y1) / 2 <= by1 + 10
