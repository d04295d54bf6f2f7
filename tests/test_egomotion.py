"""Known-answer tests of the camera's own motion (rrmon.motion.camera, corners, summary)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rrmon.frames import ArrayFrame
from rrmon.motion.camera import (
    EgoTracker,
    PacedTracker,
    decompose,
    similarity_matrix,
)
from rrmon.motion.corners import trackable

W, H = 640, 360
CENTRE = ((W - 1) / 2.0, (H - 1) / 2.0)


def texture(seed: int = 0) -> np.ndarray:
    """A scene with corners at many scales: blurred noise plus some rectangles."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (H, W)).astype(np.float32), (0, 0), 2.5)
    img = (img - img.mean()) * 4.0 + 128.0
    for _ in range(60):
        x, y = rng.integers(0, W - 40), rng.integers(0, H - 40)
        cv2.rectangle(
            img, (int(x), int(y)), (int(x) + 25, int(y) + 18), float(rng.uniform(0, 255)), -1
        )
    return np.clip(img, 0, 255).astype(np.uint8)


def warped(img: np.ndarray, dx: float, dy: float, rot: float, scale: float) -> np.ndarray:
    m = similarity_matrix(dx, dy, rot, scale, CENTRE)[:2]
    return cv2.warpAffine(img, m, (W, H), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def measured(dx: float, dy: float, rot: float, scale: float, people=()):
    img = texture()
    tracker = EgoTracker(width_px=320)
    assert tracker.step(ArrayFrame(0.0, img), list(people)).method == "reference"
    return tracker.step(ArrayFrame(0.1, warped(img, dx, dy, rot, scale)), list(people))


@pytest.mark.parametrize(
    ("dx", "dy", "rot", "scale"),
    [(3.3, -1.7, 0.0, 1.0), (0.0, 0.0, 0.6, 1.0), (0.0, 0.0, 0.0, 1.012), (-2.2, 4.1, -0.4, 0.99)],
)
def test_known_motion_is_recovered(dx, dy, rot, scale):
    m = measured(dx, dy, rot, scale)
    assert m.ok and m.method == "features" and m.inliers >= 50
    assert abs(m.dx - dx) < 0.1 and abs(m.dy - dy) < 0.1
    assert abs(m.rotation_deg - rot) < 0.05
    assert abs(m.scale - scale) < 0.002
    assert m.residual_px < 0.5


def test_people_are_left_out():
    """A person moving on their own inside their box does not pull the estimate."""
    img = texture()
    cur = warped(img, 1.5, 0.0, 0.0, 1.0)
    box = (200, 60, 420, 330)
    cur[60:330, 200:420] = warped(img, -6.0, 5.0, 0.0, 1.0)[60:330, 200:420]
    tracker = EgoTracker(width_px=320)
    tracker.step(ArrayFrame(0.0, img), [box])
    m = tracker.step(ArrayFrame(0.1, cur), [box])
    assert abs(m.dx - 1.5) < 0.1 and abs(m.dy) < 0.1


def test_pose_accumulates_across_key_frames():
    """A steady drift well past the key frame's renewal stays unbiased (no random walk)."""
    img = texture()
    tracker = EgoTracker(width_px=320)
    for i in range(40):
        tracker.step(ArrayFrame(i / 10, warped(img, 1.0 * i, 0.3 * i, 0.0, 1.0)), [])
    dx, dy, rot, s = decompose(tracker.pose, CENTRE)
    assert abs(dx - 39.0) < 0.3 and abs(dy - 11.7) < 0.3 and abs(rot) < 0.05 and abs(s - 1) < 0.002


def test_noise_is_no_scene_to_measure_on():
    # a bare room under heavy sensor noise, the camera still: the noise's own "corners"
    # are not kept, so nothing is measured and the pose never wanders
    rng = np.random.default_rng(3)
    room = np.clip(60 + 10 * np.linspace(0, 1, W)[None, :] + np.zeros((H, 1)), 0, 255)
    tracker = EgoTracker()
    for i in range(20):
        noisy = np.clip(room + rng.normal(0, 8.0, (H, W)), 0, 255).astype(np.uint8)
        tracker.step(ArrayFrame(i / 10, noisy), [])
        assert not tracker.measurable
    assert np.allclose(tracker.pose, np.eye(3))


def test_corners_above_the_noise_are_trackable():
    rng = np.random.default_rng(4)
    board = ((np.indices((180, 320)) // 20).sum(0) % 2 * 120 + 60).astype(np.float64)
    pts = np.array([[20.0, 20.0], [40.0, 60.0], [30.0, 20.0]], np.float32)  # 2 corners, an edge
    noisy = np.clip(board + rng.normal(0, 4.0, board.shape), 0, 255).astype(np.uint8)
    assert trackable(noisy, pts, (11, 11)).tolist() == [True, True, False]
    flat = np.clip(100 + rng.normal(0, 4.0, board.shape), 0, 255).astype(np.uint8)
    assert not trackable(flat, pts, (11, 11)).any()


def test_featureless_frame_gives_no_estimate():
    flat = np.full((H, W), 90, np.uint8)
    tracker = EgoTracker()
    tracker.step(ArrayFrame(0.0, flat), [])
    assert not tracker.step(ArrayFrame(0.1, flat), []).ok
    assert np.allclose(tracker.pose, np.eye(3))


# ---------------------------------------------------------------- the gate (rrmon.breathing.window)

FS = 10.0


def camera(t: np.ndarray, seed: int, in_band: float) -> np.ndarray:
    """A trotting camera's displacement (px, x and y): a 2 Hz step with its harmonic and
    an irregular sway of ``in_band`` px inside the respiratory band."""
    rng = np.random.default_rng(seed)
    bob = 2.0 * np.sin(2 * np.pi * 2.0 * t) + 0.5 * np.sin(2 * np.pi * 4.0 * t + 1.0)
    f, p = rng.uniform(0.15, 0.5, 3), rng.uniform(0, 6.3, 3)
    sway = np.sin(2 * np.pi * f[0] * t + p[0]) + 0.3 * np.sin(
        2 * np.pi * f[1:, None] * t + p[1:, None]
    ).sum(0)
    return np.stack([0.3 * bob + 0.5 * in_band * sway, bob + in_band * sway], axis=1)


def summary(t: np.ndarray, shift: np.ndarray, precision_px: float | None = None):
    """The window's motion summary; ``precision_px`` each frame's estimate error."""
    from rrmon.motion.summary import EgoMotionSummary

    n = t.size
    return EgoMotionSummary(
        t,
        shift,
        np.zeros(n),
        np.ones(n),
        np.ones(n, bool),
        np.full(n, 0.05),
        60.0,
        640,
        shift,
        np.zeros(n, bool),
        None if precision_px is None else np.full(n, precision_px),
    )


def chest(t: np.ndarray, shift: np.ndarray, breathing: float, seed: int) -> np.ndarray:
    """64 block signals that see the camera through gains of their own (their gradients)
    and, if ``breathing`` > 0, a 15 BPM breath."""
    rng = np.random.default_rng(seed + 1)
    gains = rng.normal(0.0, 1.0, (2, 64))
    breath = breathing * np.sin(2 * np.pi * 0.25 * t)[:, None] * rng.uniform(0.5, 1.0, 64)
    return shift @ gains + breath + 0.05 * rng.standard_normal((t.size, 64))


def analysed(x, t, motion=None, px_per_m=None):
    from rrmon.breathing.window import WindowMethod, analyse_window
    from rrmon.config import Modality, load_profile

    m = WindowMethod.from_profile(load_profile(), Modality.RGB)
    return analyse_window(t, x, start=10.0, end=25.0, method=m, motion=motion, px_per_m=px_per_m)


@pytest.mark.parametrize("seed", range(4))
def test_moving_camera_without_breathing_gives_no_rate(seed):
    t = np.arange(0, 25, 1 / FS)
    shift = camera(t, seed, in_band=1.0)
    x = chest(t, shift, breathing=0.0, seed=seed)
    w, history = analysed(x, t, summary(t, shift))
    assert w.camera_moving and not w.accepted and w.rr_bpm is None
    assert w.reason == "camera_motion" and w.breathing == "unknown"
    assert w.motion_explained is not None and w.motion_explained > 0.9
    assert history.breathing == type(history.breathing)()  # the baseline did not advance


def test_unmeasured_motion_is_what_gets_a_rate():
    """The same window without its motion: the camera's sway passes for breathing (the
    lie the gate exists for), so the test above cannot pass by itself."""
    t = np.arange(0, 25, 1 / FS)
    shift = camera(t, 0, in_band=1.0)
    w, _ = analysed(chest(t, shift, breathing=0.0, seed=0), t)
    assert w.accepted and w.camera_moving is None


@pytest.mark.parametrize("seed", range(4))
def test_breathing_under_gait_bob_gives_its_rate(seed):
    t = np.arange(0, 25, 1 / FS)
    shift = camera(t, seed, in_band=0.15)
    x = chest(t, shift, breathing=0.4, seed=seed)
    w, _ = analysed(x, t, summary(t, shift))
    assert w.camera_moving and w.accepted, w.reason
    assert abs(w.rr_bpm - 15.0) < 1.0
    assert w.motion_hz == pytest.approx(2.0, abs=0.1)


def slow_chest(t: np.ndarray, shift: np.ndarray, seed: int) -> np.ndarray:
    """The chest under ``shift`` with a 6 BPM rhythm and its second harmonic: slower
    than the band, which sees the harmonic at 12 BPM."""
    rng = np.random.default_rng(seed + 1)
    slow = np.sin(2 * np.pi * 0.1 * t) + 0.3 * np.sin(2 * np.pi * 0.2 * t)
    x = chest(t, shift, breathing=0.0, seed=seed)
    return x + slow[:, None] * rng.uniform(0.5, 1.0, 64)


@pytest.mark.parametrize("seed", range(3))
def test_moving_camera_never_concludes_breathing_below_the_band(seed):
    """A slow rhythm while the camera moves is as much the camera's slide, pan or sway
    as the chest's: no "slower than the band" verdict (and so no warning), its reason is
    the camera's; the same signal from a still camera is the danger sign it is."""
    from rrmon.breathing.aggregate import window_warnings

    t = np.arange(0, 25, 1 / FS)
    shift = camera(t, seed, in_band=0.15)
    still, _ = analysed(slow_chest(t, np.zeros_like(shift), seed), t)
    assert still.reason == "below_band" and window_warnings([still], (8, 35))
    w, history = analysed(slow_chest(t, shift, seed), t, summary(t, shift))
    assert w.camera_moving and not w.accepted and w.rr_bpm is None
    assert w.reason == "camera_motion" and w.breathing == "unknown"
    assert not window_warnings([w], (8, 35))
    assert history.breathing == type(history.breathing)()


def test_still_camera_is_judged_as_without_motion():
    t = np.arange(0, 25, 1 / FS)
    rng = np.random.default_rng(3)
    still = 0.03 * rng.standard_normal((t.size, 2))  # the estimate's own noise
    x = chest(t, np.zeros((t.size, 2)), breathing=0.4, seed=3)
    with_m, _ = analysed(x, t, summary(t, still))
    without, _ = analysed(x, t)
    assert with_m.camera_moving is False
    assert (with_m.accepted, with_m.rr_bpm, with_m.reason) == (
        without.accepted,
        without.rr_bpm,
        without.reason,
    )


def vibration(t: np.ndarray, seed: int, rms_px: float) -> np.ndarray:
    """A standing robot's shake (px, x and y): 12 random sinusoids of 6–15 Hz per axis
    (``rrmon.simulate.motion``), aliased by the frame rate, of ``rms_px`` in all."""
    rng = np.random.default_rng([seed, 5])
    f, p = rng.uniform(6.0, 15.0, (2, 12)), rng.uniform(0, 6.3, (2, 12))
    x = np.sin(2 * np.pi * f[:, :, None] * t + p[:, :, None]).sum(1).T
    return rms_px * x / np.sqrt((x**2).sum(1).mean())


PX_PER_M = 150.0  # a subject at 3 m on a 640-px frame: 1 mm of breathing is 0.15 px


@pytest.mark.parametrize("seed", range(3))
def test_standing_robot_vibration_is_not_camera_moving(seed):
    """A still camera on a standing robot that shakes by 0.6 px rms (twice the old
    threshold of 0.32 px at 640 px; every window of a tripod video was called moving):
    the compensation removes it to within its estimate's error, far below 1 mm of
    breathing at the subject's scale, so the window is not moving; it concludes as a
    still one does and gives the rate."""
    t = np.arange(0, 25, 1 / FS)
    shift = vibration(t, seed, 0.6)
    x = chest(t, shift, breathing=0.4, seed=seed)
    w, history = analysed(x, t, summary(t, shift, 0.1), px_per_m=PX_PER_M)
    assert w.camera_moving is False and w.accepted, w.reason
    assert abs(w.rr_bpm - 15.0) < 1.0
    assert w.motion_rms_px > 0.5 and w.motion_left_px < 0.15
    assert history.breathing != type(history.breathing)()  # the baseline advanced
    # without the subject's scale nothing weighs it: moving, as before
    unscaled, _ = analysed(x, t, summary(t, shift))
    assert unscaled.camera_moving is True


@pytest.mark.parametrize("seed", range(3))
def test_trotting_camera_is_still_moving_at_the_subjects_scale(seed):
    t = np.arange(0, 25, 1 / FS)
    shift = camera(t, seed, in_band=0.15)
    w, _ = analysed(chest(t, shift, breathing=0.4, seed=seed), t, summary(t, shift, 0.1), PX_PER_M)
    assert w.camera_moving is True and w.accepted, w.reason
    assert abs(w.rr_bpm - 15.0) < 1.0


@pytest.mark.parametrize("seed", range(3))
def test_camera_sway_that_explains_the_chest_is_moving_at_the_subjects_scale(seed):
    """A sub-pixel in-band sway with no breathing: compensable, but the fit explains the
    chest's power (camera_explained fails), so more was there than it could vouch for."""
    t = np.arange(0, 25, 1 / FS)
    shift = 0.6 * (camera(t, seed, in_band=1.0) - camera(t, seed, in_band=0.0))
    w, _ = analysed(chest(t, shift, breathing=0.0, seed=seed), t, summary(t, shift, 0.1), PX_PER_M)
    assert w.camera_moving is True and not w.accepted and w.reason == "camera_motion"


# ---------------------------------------------------------------- blocks that follow the camera


def test_shifted_blocks_read_the_moved_picture():
    from rrmon.signal.blocks import BlockMotion, block_grid, sample_frame

    img = texture().astype(np.float32)
    grid = block_grid((200, 100, 360, 260), (H, W), 4, 20)
    moved = np.roll(img, (3, -5), axis=(0, 1))  # the picture moved down 3, left 5
    still = sample_frame(ArrayFrame(0.0, img), grid, "gray")
    assert np.allclose(sample_frame(ArrayFrame(0.1, moved), grid, "gray", (-5, 3)), still)
    assert not np.allclose(sample_frame(ArrayFrame(0.1, moved), grid, "gray"), still)
    # block motion: a shift that follows the camera leaves the measured position smooth
    motion = BlockMotion()
    motion.regrid(grid)
    motion.step(ArrayFrame(0.0, img))
    pos = motion.step(ArrayFrame(0.1, warped(img.astype(np.uint8), 0.0, 3.2, 0.0, 1.0)), (0, 3))
    assert np.median(pos) == pytest.approx(3.2, abs=0.15)


def test_paced_tracker_measures_every_other_frame_and_carries_the_pose_between():
    """At 30 fps and ``max_fps`` 15, half the frames are measured; a camera panning at a
    steady 0.6 px per frame is measured within 0.1 px and carried on within 0.15 px (the
    last measurement's error plus that of the step that gives the velocity)."""
    img = texture()
    inner = EgoTracker(width_px=320)
    calls = []
    step = inner.step
    inner.step = lambda frame, people: calls.append(frame.t) or step(frame, people)
    paced = PacedTracker(inner, max_fps=15.0)
    for k in range(12):
        t = k / 30.0
        paced.step(ArrayFrame(t, warped(img, 0.6 * k, -0.3 * k, 0.0, 1.0)), [], t, 1 / 30)
        dx, dy, _, _ = decompose(paced.pose, CENTRE)
        if k >= 2:  # two measured frames give the velocity
            tol = 0.1 if k % 2 == 0 else 0.15
            assert abs(dx - 0.6 * k) < tol and abs(dy + 0.3 * k) < tol, k
    assert calls == [k / 30.0 for k in range(0, 12, 2)]


def test_paced_tracker_measures_every_frame_below_twice_its_rate():
    """At 20 fps skipping a frame would leave 0.1 s between measurements: none is."""
    img = texture()
    paced = PacedTracker(EgoTracker(width_px=320), max_fps=15.0)
    methods = [paced.step(ArrayFrame(k / 20, img), [], k / 20, 1 / 20).method for k in range(5)]
    assert methods == ["reference"] + ["features"] * 4
