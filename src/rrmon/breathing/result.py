"""One analysed window, as the report writes it (paper §III-D/E).

``WindowResult`` is what ``rrmon.breathing.window.analyse_window`` returns: the window's
rate or the reason it has none, its SQI, breathing verdict, motion and the gates it was
evaluated on (``rrmon.breathing.gates``); ``to_dict`` is the report's ``windows[]`` entry
and ``WINDOW_FIELDS`` the columns of ``windows.csv`` (the gates stay out of it: a list
has no column).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from rrmon.breathing.gates import GATES
from rrmon.breathing.presence import UNKNOWN, Event
from rrmon.jsonfmt import rounded, significant
from rrmon.signal.gates import GateCheck
from rrmon.signal.reasons import Reason


def _no_trace() -> np.ndarray:
    return np.zeros(0, dtype=np.float32)


@dataclass(frozen=True, slots=True)
class WindowResult:
    """One analysed window: the report's ``windows`` entries (paper §III-D/E).

    Times are seconds on the engine's clock (from the input's first frame). ``breathing``
    and the amplitude fields come from ``rrmon.breathing.presence`` (signal units: block intensity);
    ``events`` are the apnea/hypopnea events this window confirmed or ended; the
    ``motion_*`` fields the camera's own motion at the chest over the window
    (``MotionCheck``; None without a measurement): rms displacement, rotation and zoom
    ranges, the fit's residual, the motion's dominant frequency and the share of the
    chest's in-band power it explained, and what a compensation leaves of it in the band
    (``motion_left_px``, compensated windows only); ``camera_moving`` whether it counted
    as moving: more motion than the compensation removes, weighed against the chest's
    breathing (``rrmon.motion.compensation.in_proportion``), or the robot's own IMU and
    odometry say so; the ``platform_*``
    fields the robot's rms angular rate and speed and the chest's image displacement
    they imply (``rrmon.motion.platform.PlatformCheck``; None without their samples);
    ``chest_motion_px`` the chest's fast rigid motion where the camera's was not measured
    (``rrmon.motion.chest``); ``subject_motion_px`` the largest displacement of the
    subject beyond the camera's that the blocks followed in the window, since the ROI was
    last set (``rrmon.motion.torso``; None where they followed the camera alone); ``person_id``
    is the person's identity with ``--people all`` (None for the single subject: the
    report's windows stay as they were). ``trace_t``, ``trace_y`` are the newest stretch
    of the breathing signal in its own units (``rrmon.breathing.window.TRACE_FS``; never written
    to reports). ``gates`` are the gates the window was evaluated on, in table order
    (``rrmon.breathing.gates``): the first failed one gave ``reason``. ``rr_ci_bpm`` is the
    rate's 90 % half-width from the error model (``rrmon.breathing.uncertainty``; None
    without a rate).
    """

    index: int
    start_s: float
    end_s: float
    accepted: bool
    rr_bpm: float | None
    sqi: float
    spectral_flatness: float
    peak_prominence: float
    autocorr: float
    coverage: float
    harmonic_correction: str
    reason: str
    fps: float
    measure: str = ""
    breathing: str = UNKNOWN
    breathing_note: str | None = None
    amplitude: float | None = None
    noise_floor: float | None = None
    amplitude_ratio: float | None = None
    snr: float | None = None
    expected_excursion: float | None = None
    expected_snr: float | None = None
    camera_moving: bool | None = None
    motion_rms_px: float | None = None
    motion_rotation_deg: float | None = None
    motion_scale_pct: float | None = None
    motion_residual_px: float | None = None
    motion_hz: float | None = None
    motion_explained: float | None = None
    motion_left_px: float | None = None
    platform_angular_rate_dps: float | None = None
    platform_speed_mps: float | None = None
    platform_motion_px: float | None = None
    chest_motion_px: float | None = None
    subject_motion_px: float | None = None
    person_id: int | None = None
    rr_ci_bpm: float | None = None
    events: tuple[Event, ...] = field(default=(), repr=False, compare=False)
    trace_t: np.ndarray = field(default_factory=_no_trace, repr=False, compare=False)
    trace_y: np.ndarray = field(default_factory=_no_trace, repr=False, compare=False)
    gates: tuple[GateCheck, ...] = field(default=(), repr=False)

    @classmethod
    def rejected(
        cls,
        index: int,
        start: float,
        end: float,
        reason: Reason,
        fps: float,
        checks: tuple[GateCheck, ...] = (),
    ) -> WindowResult:
        """A window rejected before its signals were scored (no SQI, no rate).

        ``checks`` are the gates it was evaluated on (``rrmon.breathing.window.sample_checks``);
        where the deciding gate is not among them (the pose stage's reasons, which
        ``rrmon.pose`` gives from the sample gate's), that gate is added, failed.
        """
        if GATES.reason(checks) != reason:
            checks = (*checks, GATES.giving(reason)[0].check(False))
        gates = GATES.ordered(checks)
        assert GATES.reason(gates) == reason, (reason, gates)
        return cls(
            index, start, end, False, None, 0.0, 1.0, 1.0, 0.0, 0.0, "", reason, fps, gates=gates
        )

    def without_trace(self) -> WindowResult:
        """The same window without its figure trace."""
        return dataclasses.replace(self, trace_t=_no_trace(), trace_y=_no_trace())

    def to_dict(self) -> dict:
        """JSON-ready fields, in ``WINDOW_FIELDS`` order."""
        return (
            {
                "index": self.index,
                "start_s": rounded(self.start_s, 3),
                "end_s": rounded(self.end_s, 3),
                "accepted": self.accepted,
                "rr_bpm": rounded(self.rr_bpm, 2),
                "rr_ci_bpm": rounded(self.rr_ci_bpm, 2),
                "sqi": rounded(self.sqi, 4),
                "spectral_flatness": rounded(self.spectral_flatness, 4),
                "peak_prominence": rounded(self.peak_prominence, 4),
                "autocorr": rounded(self.autocorr, 4),
                "coverage": rounded(self.coverage, 4),
                "harmonic_correction": self.harmonic_correction or None,
                "reason": str(self.reason) if self.reason else None,
                "fps": rounded(self.fps, 2),
                "measure": self.measure or None,
                "breathing": self.breathing,
                "breathing_note": str(self.breathing_note) if self.breathing_note else None,
                "amplitude": significant(self.amplitude),
                "noise_floor": significant(self.noise_floor),
                "amplitude_ratio": rounded(self.amplitude_ratio, 4),
                "snr": significant(self.snr),
                "expected_excursion": significant(self.expected_excursion),
                "expected_snr": significant(self.expected_snr),
                "camera_moving": self.camera_moving,
                "motion_rms_px": rounded(self.motion_rms_px, 3),
                "motion_rotation_deg": rounded(self.motion_rotation_deg, 3),
                "motion_scale_pct": rounded(self.motion_scale_pct, 3),
                "motion_residual_px": rounded(self.motion_residual_px, 3),
                "motion_hz": rounded(self.motion_hz, 3),
                "motion_explained": rounded(self.motion_explained, 4),
                "motion_left_px": rounded(self.motion_left_px, 4),
                "platform_angular_rate_dps": rounded(self.platform_angular_rate_dps, 3),
                "platform_speed_mps": rounded(self.platform_speed_mps, 3),
                "platform_motion_px": rounded(self.platform_motion_px, 3),
                "chest_motion_px": rounded(self.chest_motion_px, 3),
                "subject_motion_px": rounded(self.subject_motion_px, 3),
            }
            | ({} if self.person_id is None else {"person_id": self.person_id})
            | {"gates": [g.to_dict() for g in self.gates]}
        )


_COLUMNS = tuple(
    f
    for f in WindowResult.__dataclass_fields__
    if f not in ("person_id", "rr_ci_bpm", "events", "trace_t", "trace_y", "gates")
)
_RATE = _COLUMNS.index("rr_bpm") + 1
WINDOW_FIELDS = (*_COLUMNS[:_RATE], "rr_ci_bpm", *_COLUMNS[_RATE:])  # the interval by the rate
