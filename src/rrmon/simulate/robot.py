"""The robot's own motion, as the camera sees it: gait, approach, wheels, pan (issue 22).

A standing robot only vibrates (``rrmon.simulate.motion``). A robot that walks, drives
or turns moves its camera by far more, and this module gives that motion per frame with
its truth, as a similarity of the image about its centre (shift dx, dy in pixels,
rotation, zoom), applied to the whole rendered frame (``Renderer.render(warp=...)``):

* ``trot``: a quadruped trotting in place. Each step lifts and drops the body (a bob of
  ``bob_m`` at the step frequency, seen as a shift of ``focal · bob / distance``) and
  pitches it; the diagonal leg pairs alternate, so the body rolls at half the step
  frequency; each footfall jolts the camera (a damped ``JOLT_HZ`` ring); the step period
  wanders by ``irregularity`` (a smoothed random walk of the step frequency), and the
  stance controller's heading corrections sway the view slowly (``wander_rad``: the
  only part of a trot inside the respiratory band, 8–35 BPM).
* ``approach``: the robot trots towards the subject from ``distance_m`` to
  ``approach_to_m`` at ``speed_m_s``, starting at ``approach_start_s``, then stands
  still (only the platform vibration remains). The zoom is ``distance_m / d(t)``.
* ``wheeled``: a wheeled robot driving on rough ground: broadband vibration of
  ``vibration_rad`` (5–30 Hz) and a slow heading wander.
* ``pan``: the camera turns slowly side to side and up and down (``pan_deg``,
  ``tilt_deg``, period ``pan_period_s``), as a pan-tilt unit scanning a scene.
* ``sidestep``: the robot shifts its stance side to side in front of the subject
  (``sidestep_m`` either way over ``pan_period_s``, with its gait's motion) and keeps
  its camera turned on the subject, so the subject stays put in the image while the
  background, ``background_m`` behind the subject, slides by parallax:
  ``focal · x(t) · (1/d − 1/(d + background_m))`` pixels. The one motion here that the
  scene's motion does not explain at the subject (``CameraPath.subject_dx``).

Every figure above is the platform's (``PLATFORMS``) unless ``gait="drawn"``: then the
trot's step frequency is drawn from 1.5–3 Hz (the trotting range of medium and large
quadrupeds and of legged robots, walking to a fast trot) and each amplitude (bob,
pitch, roll, yaw, jolt, wander, a wheeled robot's vibration) from half to two or three
times the platform's, the irregularity from 2–12 %, all from the scenario's seed
(``draw_gait``): a gait nobody tuned to. ``rolling_shutter_ms`` reads the rows of each
frame out over that time, top to bottom, as a CMOS rolling shutter does (20–33 ms is
common): the camera's motion during the read-out skews and stretches the frame
(``CameraPath.readout_dx``, ``readout_dy``), and a footfall's ring wobbles it.

Limits of the model, stated plainly: apart from ``sidestep`` the scene is a plane (no
parallax between the subject and the background: the whole frame moves as one); in a
``sidestep`` every person stands at the subject's distance, and the background is a
plane; an approach is the view from where it ends (``approach_to_m``) zoomed out by
``approach_to_m / d(t)`` before (the far frames lose detail as a far view does, the
frame's uncovered edge repeats its last pixels); the person's own breathing and sway
are rendered at that distance and scaled with the frame. Platform figures: SPOT's top
speed 1.6 m/s (Boston Dynamics' Spot specification sheet), Vision 60's 3 m/s (Ghost
Robotics' specification) and Husky's 1.0 m/s (Clearpath Robotics' Husky datasheet) are
published; the step frequency of a trot (~2 Hz for SPOT, from published gait
observations of medium quadrupeds and SPOT videos), the bob, roll, jolt and wander
amplitudes are assumptions of plausible order, not measurements of these robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rrmon.errors import UsageError

KINDS = ("none", "trot", "approach", "wheeled", "pan", "sidestep")
GAITS = ("platform", "drawn")
MAX_READOUT_MS = 50.0  # a frame read out for longer than this is not a video camera's
STEP_HZ = (1.5, 3.0)  # drawn trots: walking to a fast trot (module docstring)
FINE_PER_FRAME = 8  # a rolling shutter's path is sampled this many times a frame
JOLT_HZ = 12.0  # ring of a footfall jolt through the body and camera mount (assumed)
JOLT_DECAY_S = 0.04  # its decay time (assumed)
WANDER_BAND_HZ = (0.1, 0.6)  # heading corrections of the stance controller (assumed)


@dataclass(frozen=True, slots=True)
class Gait:
    """One platform's motion figures (see the module docstring for which are published).

    ``legged``: trots (otherwise it drives on wheels); ``step_hz``: steps per second of a
    trot; ``bob_m``: peak body lift per step; ``pitch_deg``, ``roll_deg``: peak pitch
    per step and roll per stride; ``jolt_rad``: peak footfall jolt; ``irregularity``:
    relative rms wander of the step frequency; ``wander_rad``: rms heading sway in
    the respiratory band; ``vibration_rad``: rms broadband vibration while driving;
    ``speed_m_s``: approach speed (half the platform's published top speed or less).
    """

    legged: bool
    step_hz: float
    bob_m: float
    pitch_deg: float
    roll_deg: float
    jolt_rad: float
    irregularity: float
    wander_rad: float
    vibration_rad: float
    speed_m_s: float
    yaw_deg: float = 0.0  # peak yaw per stride (half the step frequency)


PLATFORMS: dict[str, Gait] = {
    # SPOT: top speed 1.6 m/s (published); trot ~2 Hz, 1 cm bob (assumed)
    "spot": Gait(True, 2.0, 0.010, 0.4, 0.6, 5e-4, 0.05, 1.0e-3, 0.0, 0.5),
    # Vision 60: top speed 3 m/s (published); a faster, stiffer trot (assumed)
    "vision60": Gait(True, 2.5, 0.015, 0.5, 0.8, 8e-4, 0.06, 1.2e-3, 0.0, 0.6),
    # Husky: wheeled, top speed 1.0 m/s (published); terrain vibration (assumed)
    "husky": Gait(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.8e-3, 1.0e-3, 0.5),
}


@dataclass(frozen=True, slots=True)
class RobotMotion:
    """What the robot does during a simulated session (``Scenario.robot``)."""

    kind: str = "none"
    approach_to_m: float = 3.0
    approach_start_s: float = 10.0
    speed_m_s: float | None = None  # None: the platform's
    pan_deg: float = 4.0
    tilt_deg: float = 1.5
    pan_period_s: float = 30.0
    sidestep_m: float = 0.3
    background_m: float = 3.0
    gait: str = "platform"  # or "drawn": a gait drawn from the seed (module docstring)
    rolling_shutter_ms: float = 0.0  # row read-out time; 0: a global shutter

    def validated(self, distance_m: float, platform: str) -> RobotMotion:
        """This motion, checked against the scene; raises ``UsageError``."""
        if self.kind not in KINDS:
            raise UsageError(f"--robot-motion must be one of {', '.join(KINDS)}, got {self.kind!r}")
        gait = PLATFORMS[platform]
        if self.kind == "trot" and not gait.legged:
            raise UsageError(f"--robot-motion trot needs a legged robot; {platform} has wheels")
        if self.kind == "wheeled" and gait.legged:
            raise UsageError(f"--robot-motion wheeled needs a wheeled robot, not {platform}")
        if self.kind == "approach" and not 2.0 <= self.approach_to_m < distance_m:
            raise UsageError(
                f"--approach-to must be at least 2 m and nearer than --distance "
                f"({distance_m:g} m), got {self.approach_to_m:g}"
            )
        if self.kind == "sidestep" and not 0.0 < self.sidestep_m <= 2.0:
            raise UsageError(f"--sidestep must be above 0 and at most 2 m, got {self.sidestep_m:g}")
        if self.kind == "sidestep" and not 0.5 <= self.background_m <= 50.0:
            raise UsageError(f"--background-behind must be 0.5–50 m, got {self.background_m:g}")
        if self.gait not in GAITS:
            raise UsageError(f"--gait must be one of {', '.join(GAITS)}, got {self.gait!r}")
        if not 0.0 <= self.rolling_shutter_ms <= MAX_READOUT_MS:
            raise UsageError(
                f"--rolling-shutter must be 0–{MAX_READOUT_MS:g} ms, "
                f"got {self.rolling_shutter_ms:g}"
            )
        if self.speed_m_s is not None and not 0.05 <= self.speed_m_s <= 3.0:
            raise UsageError(f"--robot-speed must be 0.05–3 m/s, got {self.speed_m_s:g}")
        return self


@dataclass(frozen=True, slots=True)
class CameraPath:
    """The camera's motion at each frame time, as the image sees it (the truth).

    ``dx``, ``dy`` pixels, ``rotation_deg`` and ``scale`` (n,) of the similarity about the
    image centre that takes the still view to frame *i*'s; ``distance_m`` (n,) the
    subject's distance; ``moving`` (n,) whether the robot walks, drives or turns;
    ``subject_dx`` (n,) the people's own shift in the still view against the scene's
    motion (parallax, ``sidestep``; None: they move with the scene); ``readout_dx``,
    ``readout_dy`` (n,) how far a rolling shutter's read-out moved the view between the
    frame's top row and its bottom one (None: a global shutter); the other figures are
    then those of the centre row.
    """

    dx: np.ndarray
    dy: np.ndarray
    rotation_deg: np.ndarray
    scale: np.ndarray
    distance_m: np.ndarray
    moving: np.ndarray
    subject_dx: np.ndarray | None = None
    readout_dx: np.ndarray | None = None  # rolling shutter: the shift from the top row
    readout_dy: np.ndarray | None = None  # to the bottom one, px (None: a global shutter)

    def to_dict(self) -> dict:
        """The sidecar's per-frame truth (``robot_motion.frames``)."""
        r = lambda a, nd: [round(float(v), nd) for v in a]  # noqa: E731
        return (
            {
                "dx_px": r(self.dx, 3),
                "dy_px": r(self.dy, 3),
                "rotation_deg": r(self.rotation_deg, 4),
                "scale": r(self.scale, 5),
                "distance_m": r(self.distance_m, 3),
                "moving": [bool(v) for v in self.moving],
            }
            | ({} if self.subject_dx is None else {"subject_dx_px": r(self.subject_dx, 3)})
            | (
                {}
                if self.readout_dx is None or self.readout_dy is None
                else {
                    "readout_dx_px": r(self.readout_dx, 3),
                    "readout_dy_px": r(self.readout_dy, 3),
                }
            )
        )


def _smooth_noise(times: np.ndarray, band: tuple[float, float], rms: float, rng) -> np.ndarray:
    """Random motion of ``rms`` inside ``band`` (Hz): a sum of 8 random sinusoids."""
    f = rng.uniform(band[0], band[1], 8)
    p = rng.uniform(0.0, 2.0 * math.pi, 8)
    a = rng.uniform(0.5, 1.0, 8)
    a *= rms * math.sqrt(2.0) / math.sqrt(float((a**2).sum()))
    return (a * np.sin(2.0 * math.pi * f * times[:, None] + p)).sum(axis=1)


def _trot(times: np.ndarray, gait: Gait, focal_px: float, distance: np.ndarray, rng):
    """(dx, dy, roll_deg) of a trot at ``times`` (see the module docstring)."""
    dt = np.diff(times, prepend=times[0])
    wobble = _smooth_noise(times, (0.05, 0.5), gait.irregularity, rng)
    phase = 2.0 * math.pi * np.cumsum(gait.step_hz * (1.0 + wobble) * dt)
    phase += rng.uniform(0.0, 2.0 * math.pi)
    lift = 0.5 * (1.0 - np.cos(phase))  # 0 at footfall, 1 at the top of each step
    dy = -focal_px * gait.bob_m * lift / distance
    dy += focal_px * math.radians(gait.pitch_deg) * np.sin(phase + 0.5)
    roll = gait.roll_deg * np.sin(0.5 * phase)
    dx = 0.3 * focal_px * gait.bob_m * np.sin(0.5 * phase) / distance
    dx += focal_px * np.tan(np.radians(gait.yaw_deg) * np.sin(0.5 * phase + 1.2))
    # footfall jolts: each phase wrap (a foot lands) rings the mount
    steps = np.flatnonzero(np.diff(np.floor(phase / (2.0 * math.pi))) > 0) + 1
    jolt = np.zeros(times.size)
    for k in steps:
        s = times[k:] - times[k]
        ring = np.exp(-s / JOLT_DECAY_S) * np.sin(2.0 * math.pi * JOLT_HZ * s + 0.3)
        jolt[k:] += gait.jolt_rad * rng.uniform(0.6, 1.0) * ring
    dy += focal_px * jolt
    dx += focal_px * _smooth_noise(times, WANDER_BAND_HZ, gait.wander_rad, rng)
    dy += 0.5 * focal_px * _smooth_noise(times, WANDER_BAND_HZ, gait.wander_rad, rng)
    return dx, dy, roll


def _gait(times: np.ndarray, gait: Gait, focal_px: float, distance: np.ndarray, rng):
    """(dx, dy, roll_deg) of the platform walking (a trot) or driving (its vibration)."""
    if gait.legged:
        return _trot(times, gait, focal_px, distance, rng)
    dx = focal_px * _smooth_noise(times, (5.0, 30.0), gait.vibration_rad, rng)
    dy = focal_px * _smooth_noise(times, (5.0, 30.0), gait.vibration_rad, rng)
    return dx, dy, np.zeros(times.size)


def draw_gait(base: Gait, seed: int) -> Gait:
    """A gait drawn from ``seed`` around the platform's ``base`` (module docstring).

    A drawn trot yaws 0.2–1° per stride (the platforms' own figures have no yaw; the
    order of their roll)."""
    rng = np.random.default_rng([seed, 123])

    def k(lo: float, hi: float) -> float:
        return float(rng.uniform(lo, hi))

    if not base.legged:
        return replace(
            base, vibration_rad=base.vibration_rad * k(0.5, 2.0),
            wander_rad=base.wander_rad * k(0.5, 2.0),
        )  # fmt: skip
    return replace(
        base,
        step_hz=k(*STEP_HZ),
        bob_m=base.bob_m * k(0.5, 2.0),
        pitch_deg=base.pitch_deg * k(0.5, 2.0),
        roll_deg=base.roll_deg * k(0.5, 2.5),
        yaw_deg=k(0.2, 1.0),
        jolt_rad=base.jolt_rad * k(0.5, 3.0),
        irregularity=k(0.02, 0.12),
        wander_rad=base.wander_rad * k(0.5, 2.0),
    )


def gait_of(motion: RobotMotion, platform: str, seed: int) -> Gait:
    """The figures ``motion`` moves with on ``platform``: the platform's, or drawn."""
    base = PLATFORMS[platform]
    return draw_gait(base, seed) if motion.gait == "drawn" else base


def camera_path(
    motion: RobotMotion,
    platform: str,
    times: np.ndarray,
    focal_px: float,
    distance_m: float,
    seed: int,
) -> CameraPath:
    """The camera's motion at ``times`` for ``motion`` on ``platform`` (the truth).

    With a rolling shutter the path is taken ``FINE_PER_FRAME`` times a frame and read
    at each frame's centre row, its first row and its last (``rolling_shutter_ms``
    later)."""
    gait = gait_of(motion, platform, seed)
    readout = motion.rolling_shutter_ms / 1000.0
    if readout <= 0.0 or motion.kind == "none" or times.size < 2:
        return _path(motion, gait, times, focal_px, distance_m, seed)
    step = float(np.median(np.diff(times))) / FINE_PER_FRAME
    fine = np.arange(0.0, float(times[-1]) + readout + 2.0 * step, step)
    p = _path(motion, gait, fine, focal_px, distance_m, seed)
    mid = times + readout / 2.0

    def at(a: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.interp(t, fine, a)

    return CameraPath(
        at(p.dx, mid),
        at(p.dy, mid),
        at(p.rotation_deg, mid),
        at(p.scale, mid),
        at(p.distance_m, mid),
        p.moving[np.searchsorted(fine, mid).clip(0, fine.size - 1)],
        None if p.subject_dx is None else at(p.subject_dx, mid),
        readout_dx=at(p.dx, times + readout) - at(p.dx, times),
        readout_dy=at(p.dy, times + readout) - at(p.dy, times),
    )


def _path(
    motion: RobotMotion,
    gait: Gait,
    times: np.ndarray,
    focal_px: float,
    distance_m: float,
    seed: int,
) -> CameraPath:
    """The camera's motion at ``times`` (a global shutter), for ``camera_path``."""
    rng = np.random.default_rng([seed, 122])
    n = times.size
    zeros, ones = np.zeros(n), np.ones(n)
    distance = np.full(n, float(distance_m))
    if motion.kind == "none":
        return CameraPath(zeros, zeros, zeros, ones, distance, np.zeros(n, bool))
    if motion.kind == "pan":
        w = 2.0 * math.pi / motion.pan_period_s
        dx = focal_px * np.tan(np.radians(motion.pan_deg) * np.sin(w * times))
        dy = focal_px * np.tan(np.radians(motion.tilt_deg) * np.sin(0.5 * w * times + 1.0))
        return CameraPath(dx, dy, zeros, ones, distance, np.ones(n, bool))
    if motion.kind == "wheeled":
        dx = focal_px * _smooth_noise(times, (5.0, 30.0), gait.vibration_rad, rng)
        dy = focal_px * _smooth_noise(times, (5.0, 30.0), gait.vibration_rad, rng)
        dx += focal_px * _smooth_noise(times, WANDER_BAND_HZ, gait.wander_rad, rng)
        dy += 0.5 * focal_px * _smooth_noise(times, WANDER_BAND_HZ, gait.wander_rad, rng)
        roll = math.degrees(gait.vibration_rad) * _smooth_noise(times, (5.0, 30.0), 1.0, rng)
        return CameraPath(dx, dy, roll, ones, distance, np.ones(n, bool))
    moving = np.ones(n, bool)
    scale = ones
    if motion.kind == "sidestep":
        x = motion.sidestep_m * np.sin(2.0 * math.pi * times / motion.pan_period_s)
        slide = focal_px * x * (1.0 / distance_m - 1.0 / (distance_m + motion.background_m))
        dx, dy, roll = _gait(times, gait, focal_px, distance, rng)
        return CameraPath(dx + slide, dy, roll, ones, distance, moving, subject_dx=-slide)
    if motion.kind == "approach":
        speed = motion.speed_m_s or gait.speed_m_s
        travel = np.clip((times - motion.approach_start_s) * speed, 0.0, None)
        distance = np.maximum(distance_m - travel, motion.approach_to_m)
        moving = (times >= motion.approach_start_s) & (distance > motion.approach_to_m)
        scale = distance_m / distance
    dx, dy, roll = _gait(times, gait, focal_px, distance, rng)
    if motion.kind == "approach":
        dx, dy, roll = dx * moving, dy * moving, roll * moving
    return CameraPath(dx, dy, roll, scale, distance, moving)
