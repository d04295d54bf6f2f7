"""What a simulated session is: ``Scenario`` and its other people (``PersonSpec``), checked.

The types apart from how they are laid out (``rrmon.simulate.crowd``) and rendered
(``rrmon.simulate.scenario``), so both of those import them and neither imports the
other.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.simulate.cameras import CAMERAS, Camera, camera_for
from rrmon.simulate.lying import COVERS, HEADS, ORIENTATIONS
from rrmon.simulate.pulse import check_heart_rate
from rrmon.simulate.randomize import Variation
from rrmon.simulate.robot import RobotMotion
from rrmon.simulate.scene import POSES
from rrmon.simulate.sensors import ENVIRONMENTS

DISTANCE_RANGE_M = (2.0, 8.0)
MAX_PEOPLE = 4


@dataclass(frozen=True, slots=True)
class PersonSpec:
    """One more person in a scene (``None``: drawn or laid out from the seed).

    Attributes
    ----------
    distance_m, pose, breathing:
        As the ``Scenario`` fields of the same names.
    offset_x:
        Horizontal position of the torso centre, share of the width from the centre
        (−0.5 … 0.5); ``None`` lets ``layout`` choose.
    orientation, head, cover:
        For ``pose="lying"``: ``supine``/``side``, ``left``/``right``,
        ``none``/``blanket``/``debris``.
    person:
        Photograph of this person (default: the scenario's).
    """

    distance_m: float = 4.0
    pose: str = "standing"
    breathing: str = "steady:15"
    offset_x: float | None = None
    orientation: str | None = None
    head: str | None = None
    cover: str | None = None
    person: str | None = None

    def validated(self, duration_s: float) -> PersonSpec:
        """This person, checked; raises ``UsageError`` with a message for a person."""
        lo, hi = DISTANCE_RANGE_M
        if not lo <= self.distance_m <= hi:
            raise UsageError(f"person distance must be {lo:g}–{hi:g} m, got {self.distance_m:g}")
        if self.pose not in POSES:
            raise UsageError(f"person pose must be one of {', '.join(POSES)}, got {self.pose!r}")
        check_lying(self.orientation, self.head, self.cover)
        if self.offset_x is not None and not -0.5 <= self.offset_x <= 0.5:
            raise UsageError(
                f"person offset must be within ±0.5 of the width, got {self.offset_x:g}"
            )
        return self


def check_lying(orientation: str | None, head: str | None, cover: str | None) -> None:
    """Raise ``UsageError`` for an unknown lying orientation, head side or cover."""
    for name, value, allowed in (
        ("--lying", orientation, ORIENTATIONS),
        ("--head", head, HEADS),
        ("--cover", cover, COVERS),
    ):
        if value is not None and value not in allowed:
            raise UsageError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")


@dataclass(frozen=True, slots=True)
class Scenario:
    """One simulated session; ``None`` fields take the camera's or modality's default.

    Attributes
    ----------
    modality, camera:
        Sensing modality and a camera name of ``rrmon.simulate.cameras.CAMERAS``
        (default: the modality's camera on SPOT, or Vision 60 for low-light).
    resolution, fps:
        Output size (width, height) and frame rate overriding the camera's.
    distance_m, pose:
        Robot-to-subject distance (2–8 m) and ``standing``/``seated``/``lying``.
    breathing:
        ``paper``, ``steady:RATE[+hold:A-B]`` or ``file:CSV`` (``rrmon.simulate.breathing``).
    duration_s, seed:
        Length in seconds; seed of every random choice (same seed, same frames).
    environment:
        ``indoor-lit``, ``indoor-dark``, ``outdoor-lit`` or ``outdoor-dark``.
    person:
        Photograph of the subject (default: the bundled ``bus.jpg``).
    lights_off_at:
        Time in seconds at which the scene's light goes off, or ``None``.
    orientation, head, cover:
        A lying subject's ``supine``/``side``, ``left``/``right`` and
        ``none``/``blanket``/``debris`` (``None``: drawn from the seed).
    others:
        Up to three more people (``rrmon.simulate.crowd.PersonSpec``).
    sway:
        Scale of everyone's postural sway (``rrmon.simulate.physiology``): 1 is the
        documented physiological amount, 0 a body that stands perfectly still.
    vibration:
        Scale of the standing robot's own shake (``rrmon.simulate.motion``: motor
        vibration and a quadruped's stance tremor): 1 is the simulator's assumed amount,
        0 a camera on a rigid tripod, 5 a shake of about 1 mrad rms.
    variation:
        Garment, room, compression, noise, defocus and light of the session
        (``rrmon.simulate.randomize``); ``None`` renders the default look.
    robot:
        What the robot does (``rrmon.simulate.robot``): ``none`` keeps the camera on a
        standing robot (vibration only); trot, approach, wheeled or pan move it.
    heart_rate:
        The pulse in everyone's skin (``rrmon.simulate.pulse``): ``None`` renders none
        (every scenario before it, unchanged to the byte), ``"drawn"`` draws each
        person's rate (45–150 BPM) from the seed, a number sets the primary subject's.
    """

    modality: Modality = Modality.RGB
    camera: str | None = None
    resolution: tuple[int, int] | None = None
    fps: float | None = None
    distance_m: float = 2.0
    pose: str = "standing"
    breathing: str = "paper"
    duration_s: float = 70.0
    seed: int = 0
    environment: str = "indoor-lit"
    person: str | None = None
    lights_off_at: float | None = None
    orientation: str | None = None
    head: str | None = None
    cover: str | None = None
    others: tuple[PersonSpec, ...] = ()
    sway: float = 1.0
    vibration: float = 1.0
    variation: Variation | None = None
    robot: RobotMotion = RobotMotion()
    heart_rate: float | str | None = None

    def validated(self) -> Scenario:
        """This scenario, checked; raises ``UsageError`` with a message for a person."""
        lo, hi = DISTANCE_RANGE_M
        if not lo <= self.distance_m <= hi:
            raise UsageError(f"--distance must be {lo:g}–{hi:g} m, got {self.distance_m:g}")
        if self.pose not in POSES:
            raise UsageError(f"--pose must be one of {', '.join(POSES)}, got {self.pose!r}")
        if self.environment not in ENVIRONMENTS:
            raise UsageError(
                f"--environment must be one of {', '.join(ENVIRONMENTS)}, got {self.environment!r}"
            )
        if not 1.0 <= self.duration_s <= 3600.0:
            raise UsageError(f"--duration must be 1–3600 s, got {self.duration_s:g}")
        if self.fps is not None and not 1.0 <= self.fps <= 120.0:
            raise UsageError(f"--fps must be 1–120, got {self.fps:g}")
        if self.resolution is not None:
            w, h = self.resolution
            if w % 2 or h % 2 or not (32 <= w <= 4096 and 32 <= h <= 4096):
                raise UsageError(f"--resolution must be even, 32–4096 pixels, got {w}x{h}")
        if self.camera is not None:
            if self.camera not in CAMERAS:
                raise UsageError(
                    f"unknown camera {self.camera!r}; choose one of {', '.join(CAMERAS)}"
                )
            if CAMERAS[self.camera].modality != self.modality:
                raise UsageError(
                    f"camera {self.camera} is {CAMERAS[self.camera].modality.value}, "
                    f"not {self.modality.value}"
                )
        if self.lights_off_at is not None:
            env = ENVIRONMENTS[self.environment]
            if env.lights_off == env.name:
                raise UsageError(f"--lights-off-at needs a lit environment, not {env.name}")
            if not 0.0 <= self.lights_off_at <= self.duration_s:
                raise UsageError("--lights-off-at must fall inside the duration")
        check_lying(self.orientation, self.head, self.cover)
        if not 0.0 <= self.sway <= 5.0:
            raise UsageError(f"--sway must be 0–5 (1: physiological), got {self.sway:g}")
        if not 0.0 <= self.vibration <= 20.0:
            raise UsageError(f"--vibration must be 0–20 (1: the default), got {self.vibration:g}")
        if len(self.others) > MAX_PEOPLE - 1:
            raise UsageError(f"at most {MAX_PEOPLE} people in a scene, got {1 + len(self.others)}")
        for other in self.others:
            other.validated(self.duration_s)
        if self.variation is not None:
            self.variation.validated()
        self.robot.validated(self.distance_m, self.resolved_camera().platform)
        check_heart_rate(self.heart_rate)
        return self

    def resolved_camera(self) -> Camera:
        """The camera this scenario records with, after the size and rate overrides."""
        cam = CAMERAS[self.camera] if self.camera else camera_for(self.modality)
        return cam.with_output(self.resolution, self.fps)

    def people(self) -> list[PersonSpec]:
        """Everyone in the scene, the primary subject first."""
        primary = PersonSpec(
            self.distance_m,
            self.pose,
            self.breathing,
            None,
            self.orientation,
            self.head,
            self.cover,
            self.person,
        )
        others = [o if o.person else replace(o, person=self.person) for o in self.others]
        return [primary, *others]

    def inputs(self) -> list[tuple[str, Path]]:
        """Files this scenario reads: (what, path)."""
        out = []
        for k, p in enumerate(self.people()):
            who = "--person" if k == 0 else f"person {k + 1}'s photograph"
            if p.person is not None and Path(p.person).is_file():
                out.append((who, Path(p.person)))
            kind, _, arg = p.breathing.partition(":")
            if kind == "file" and arg:
                out.append((f"person {k + 1}'s breathing file" if k else "--breathing", Path(arg)))
        return out
