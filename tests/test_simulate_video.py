"""Simulated videos: decodable, deterministic, lit as their environment, true to the sidecar."""

from __future__ import annotations

import json

import av
import cv2
import numpy as np
import pytest

from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.simulate import Scenario, make_test_video, simulate, simulate_multi
from rrmon.simulate.cameras import camera_for
from rrmon.simulate.person import load_subject
from rrmon.simulate.scene import place

pytestmark = pytest.mark.slow


def _luma(path) -> tuple[np.ndarray, np.ndarray]:
    """Decoded limited-range luma planes (N×H×W uint8) and their timestamps in seconds."""
    with av.open(str(path)) as container:
        frames = list(container.decode(video=0))
    ys = np.stack([f.to_ndarray()[: f.height] for f in frames])
    return ys, np.array([f.time for f in frames])


def test_same_seed_same_frames(tmp_path) -> None:
    kw = dict(duration_s=2.0, resolution=(160, 96), fps=10.0, distance_m=3.0)
    simulate(Scenario(seed=5, **kw), tmp_path / "a.mp4")
    simulate(Scenario(seed=5, **kw), tmp_path / "b.mp4")
    simulate(Scenario(seed=6, **kw), tmp_path / "c.mp4")
    a, b, c = (_luma(tmp_path / f"{n}.mp4")[0] for n in "abc")
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


# (modality, environment, brightness range B of the paper's §III-A rule, on 0–255)
LOOKS = [
    (Modality.RGB, "indoor-lit", (90, 140)),
    (Modality.RGB, "outdoor-lit", (90, 150)),
    (Modality.RGB, "indoor-dark", (15, 60)),
    (Modality.RGB, "outdoor-dark", (0, 15)),
    (Modality.NIR, "indoor-dark", (3, 80)),
    (Modality.THERMAL, "outdoor-dark", (20, 200)),
    (Modality.LOWLIGHT, "outdoor-dark", (10, 60)),
    (Modality.LOWLIGHT, "indoor-lit", (70, 130)),
]


@pytest.mark.parametrize("pose", ["standing", "seated", "lying"])
@pytest.mark.parametrize(("modality", "environment", "brightness"), LOOKS)
def test_every_modality_and_pose_decodes(tmp_path, modality, environment, brightness, pose):
    fps, duration = 10.0, 1.5
    out = tmp_path / "v.mp4"
    doc = simulate(
        Scenario(
            modality=modality,
            environment=environment,
            pose=pose,
            distance_m=4.0,
            duration_s=duration,
            resolution=(192, 108),
            fps=fps,
            seed=2,
        ),
        out,
    )
    ys, ts = _luma(out)
    assert ys.shape == (15, 108, 192) == (doc["frames"], 108, 192)
    assert np.allclose(ts, np.arange(15) / fps, atol=1e-6)
    b = (ys.mean() - 16.0) * 255.0 / 219.0
    assert brightness[0] <= b <= brightness[1], b
    assert json.loads(out.with_suffix(".json").read_text())["camera"]["modality"] == modality


def _rise(crops: np.ndarray) -> np.ndarray:
    """Upward shift (px) of each crop against the first, by phase correlation."""
    crops = crops.astype(np.float32)
    window = cv2.createHanningWindow((crops.shape[2], crops.shape[1]), cv2.CV_32F)
    return np.array([-cv2.phaseCorrelate(crops[0], c, window)[0][1] for c in crops])


def _chest_motion(ys: np.ndarray, box) -> np.ndarray:
    """Chest rise (px) against the first frame, less the whole picture's shake."""
    x0, y0, x1, y1 = box
    return _rise(ys[:, y0:y1, x0:x1]) - _rise(ys)


def _peak_bpm(x: np.ndarray, fs: float) -> float:
    x = (x - x.mean()) * np.hanning(x.size)
    spec = np.abs(np.fft.rfft(x, n=8192))
    freqs = np.fft.rfftfreq(8192, 1.0 / fs) * 60.0
    band = (freqs >= 5.0) & (freqs <= 40.0)
    return float(freqs[band][np.argmax(spec[band])])


def test_measured_chest_motion_matches_the_truth(tmp_path) -> None:
    """Phase correlation of the decoded chest region recovers the sidecar's rates and hold."""
    fps = 10.0
    out = tmp_path / "paper.mp4"
    doc = simulate(
        Scenario(breathing="paper", duration_s=70.0, resolution=(640, 360), fps=fps, seed=7),
        out,
    )
    ys, _ = _luma(out)
    motion = _chest_motion(ys, doc["geometry"]["chest_box"])
    t = np.arange(motion.size) / fps
    phase = np.array(doc["truth"]["phase"])
    rate = np.array(doc["truth"]["rate_bpm"])
    normal = np.flatnonzero(phase == "normal")
    deep = np.flatnonzero(phase == "deep")
    sel_n = (t >= normal[0]) & (t < normal[-1] + 1)
    sel_d = (t >= deep[0]) & (t < deep[-1] + 1)
    sel_h = (t >= 32.0) & (t < 49.0)
    assert _peak_bpm(motion[sel_n], fps) == pytest.approx(np.median(rate[normal]), abs=1.5)
    assert _peak_bpm(motion[sel_d], fps) == pytest.approx(np.median(rate[deep]), abs=1.5)
    # the chest really moves by the truth's amplitude, and stands still in the hold
    expected_px = doc["truth"]["max_rise_mm"] * doc["geometry"]["px_per_mm"]
    assert np.ptp(motion[sel_d]) == pytest.approx(expected_px, rel=0.35)
    assert motion[sel_h].std() < 0.35 * motion[sel_n].std()
    assert motion[sel_h].std() < 0.06


def test_lying_foreshortening_grows_with_distance() -> None:
    """Shoulder–hip separation shrinks with distance, the torso's height faster (§V-B)."""
    subject = load_subject()
    cam = camera_for(Modality.LOWLIGHT)
    sep, aspect = [], []
    for d in (2.0, 4.0, 6.0, 8.0):
        kp = place(subject, cam, d, "lying", 0.0).keypoints[[5, 6, 11, 12]]
        sep.append(float(np.linalg.norm(kp[:2].mean(axis=0) - kp[2:].mean(axis=0))))
        aspect.append(float(np.ptp(kp[:, 1]) / np.ptp(kp[:, 0])))
    assert all(a > b for a, b in zip(sep, sep[1:], strict=False))
    assert all(a > b for a, b in zip(aspect, aspect[1:], strict=False))
    assert aspect[-1] < 0.4 * aspect[0]


def test_lights_off_darkens_rgb_but_not_thermal(tmp_path) -> None:
    kw = dict(duration_s=5.0, resolution=(160, 96), fps=10.0, lights_off_at=2.0)
    rgb = simulate(Scenario(**kw), tmp_path / "rgb.mp4")["light"]["brightness_per_second"]
    th = simulate(Scenario(modality=Modality.THERMAL, **kw), tmp_path / "th.mp4")
    th_b = th["light"]["brightness_per_second"]
    assert rgb[0] > 60 > rgb[4]
    assert th_b[4] == pytest.approx(th_b[0], rel=0.05)


def test_multi_modality_recording_shares_the_scene(tmp_path) -> None:
    paths = simulate_multi(
        Scenario(duration_s=2.0, resolution=(160, 96), fps=10.0, seed=3),
        ["rgb", "nir", "thermal"],
        tmp_path / "spot",
    )
    docs = {m: json.loads(p.with_suffix(".json").read_text()) for m, p in paths.items()}
    assert {d["camera"]["platform"] for d in docs.values()} == {"spot"}
    truths = [d["truth"] for d in docs.values()]
    assert all(t == truths[0] for t in truths)
    for path in paths.values():
        assert _luma(path)[0].shape[0] == 20


def test_make_test_video_returns_truth(tmp_path) -> None:
    truth = make_test_video(
        tmp_path / "t.mp4", rate_bpm=20.0, duration_s=3.0, resolution=(160, 96), fps=10.0
    )
    assert truth["truth"]["expected_rr_bpm"] == pytest.approx(20.0, rel=0.1)
    assert truth["frames"] == 30
    assert truth["expected_rr_bpm"] == truth["truth"]["expected_rr_bpm"]


@pytest.mark.parametrize(
    "bad",
    [
        dict(distance_m=9.0),
        dict(pose="kneeling"),
        dict(environment="cave"),
        dict(resolution=(161, 96)),
        dict(camera="flir-c5"),
        dict(camera="nope"),
        dict(environment="indoor-dark", lights_off_at=1.0),
    ],
)
def test_bad_scenarios_are_usage_errors(tmp_path, bad) -> None:
    with pytest.raises(UsageError):
        simulate(Scenario(duration_s=1.0, **bad), tmp_path / "x.mp4")
