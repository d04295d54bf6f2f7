"""Configuration: every constant of the method in one place, profiles as data.

The defaults below are the paper's constants (each field cites its section). A platform
profile (``profiles/<platform>.yaml``, shipped in the package) sets what differs between
robots: the cameras it carries, how it chooses among them (paper §III-A) and its SQI
thresholds (paper Table "Modality-Specific SQI Threshold Configuration"). A user file
given with ``--config`` overrides any field; unknown keys, wrong types and out-of-range
values are reported with the field's name before any work starts.
"""

from __future__ import annotations

from enum import StrEnum
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic.fields import FieldInfo

from rrmon.errors import ConfigError
from rrmon.profiles.reading import read_yaml


class Modality(StrEnum):
    """The four sensing modalities of paper §III-A."""

    RGB = "rgb"
    NIR = "nir"
    THERMAL = "thermal"
    LOWLIGHT = "lowlight"


PLATFORMS = ("generic", "spot", "vision60", "husky", "dtc")
# settings shipped beside the profiles that --config names instead of a file: ``paper``,
# the paper's own method for reproducing its tables (profiles/paper.yaml)
OVERLAYS = ("paper",)
AUTO = "auto"  # --modality auto: choose by the brightness rule (paper §III-A)
MODALITY_CHOICES = (AUTO, *(m.value for m in Modality))


def _numeric(annotation: Any) -> bool:
    """Whether a field holds a number (``float``, ``int`` or either or None)."""
    kinds = get_args(annotation) if get_origin(annotation) in (Union, UnionType) else (annotation,)
    return any(k in (int, float) for k in kinds)


class _Strict(BaseModel):
    # nan passes no range check as "not a number": pydantic would call it out of range
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_booleans_as_numbers(cls, data: Any) -> Any:
        """``redetect_s: true`` is not 1 s: YAML's true/false is no number (pydantic's
        lax mode would read it as 1 or 0)."""
        if isinstance(data, dict):
            for name, info in cls.model_fields.items():
                value = data.get(name)
                if isinstance(value, bool) and _numeric(info.annotation):
                    raise ValueError(f"{name} must be a number, not {str(value).lower()}")
        return data


class Thresholds(_Strict):
    """Hard gates and acceptance level of one modality (paper Table III, §III-D)."""

    sqi_min: float = Field(ge=0.0, le=1.0, description="accept when SQI >= this")
    flatness_max: float = Field(gt=0.0, le=1.0, description="reject unless SF < this")
    prominence_min: float = Field(ge=1.0, le=100.0, description="reject unless P > this")


class Selection(_Strict):
    """Brightness-adaptive modality selection (paper §III-A).

    ``B > rgb_min_brightness`` selects RGB on every platform. Below it the platform's
    ``dim`` modality is used, and below ``dark_max_brightness`` its ``dark`` modality
    ("near-complete darkness" on SPOT; the paper gives no number, 15 is our choice).
    """

    rgb_min_brightness: float = Field(default=60.0, ge=0.0, le=255.0)
    dark_max_brightness: float = Field(default=15.0, ge=0.0, le=255.0)
    dim: Modality | None = None
    dark: Modality | None = None
    hysteresis: float = Field(
        default=8.0, ge=0.0, le=100.0, description="brightness margin for live switching"
    )

    @model_validator(mode="after")
    def _ordered(self) -> Selection:
        if self.dark_max_brightness > self.rgb_min_brightness:
            raise ValueError("dark_max_brightness must not exceed rgb_min_brightness")
        return self


def _complete_modalities(given: dict[Modality, Any], defaults: dict[Modality, Any]) -> None:
    """A user's file may name some modalities; the others keep their defaults."""
    given.update({m: v for m, v in defaults.items() if m not in given})


class SignalConfig(_Strict):
    """Signal extraction and filtering (paper §III-C)."""

    discard_frames: int = Field(default=30, ge=0, le=10_000)
    discard_max_s: float = Field(
        default=3.0,
        ge=0.0,
        le=600.0,
        description="the discard ends after this many seconds at low frame rates",
    )
    grid_size: int = Field(default=8, ge=1, le=32, description="grid_size² points (64)")
    block_px: int = Field(default=20, ge=1, le=200, description="block side in pixels")
    layout: Literal["paper", "adaptive"] = Field(
        default="paper",
        description="paper = block_px blocks, overlapping on a small ROI; adaptive = blocks "
        "no larger than their grid cell (rrmon.signal.blocks.chest_block_px)",
    )
    band_bpm: tuple[float, float] = (8.0, 35.0)
    filter_order: int = Field(default=5, ge=1, le=10)
    top_k: int = Field(default=10, ge=1, le=1024)
    selection: Literal["energy", "periodicity"] = Field(
        default="energy",
        description="top-k by band-passed energy (paper Eq. (1)) or by periodicity",
    )
    measure: Literal["auto", "intensity", "motion"] = Field(
        default="auto",
        description="intensity = the paper's block means; motion = each block's vertical "
        "displacement (rrmon.signal.blocks.block_flow); auto = both measured, each window uses "
        "the one standing highest above its own noise floor "
        "(rrmon.breathing.verdict.choose_measure)",
    )
    background_components: int = Field(
        default=0,
        ge=0,
        le=8,
        description="common modes of background blocks removed from the chest; 0 = paper",
    )
    background_margin: float = Field(
        default=0.15, ge=0.0, le=2.0, description="person box growth before background"
    )

    @model_validator(mode="after")
    def _band(self) -> SignalConfig:
        lo, hi = self.band_bpm
        if not 1.0 <= lo < hi <= 120.0:
            raise ValueError("band_bpm must be (low, high) with 1 <= low < high <= 120")
        return self


class WindowConfig(_Strict):
    """Sliding windows and the spectral estimate behind the SQI (paper §III-D).

    ``history_s`` of earlier samples are filtered together with each window and then
    dropped, so a live monitor and an offline run filter exactly the same samples.
    ``welch_segment_s`` and ``nfft`` set the Welch estimate; the paper names Welch but
    not its parameters.
    """

    window_s: float = Field(default=15.0, ge=4.0, le=600.0)
    step_s: float = Field(default=5.0, ge=0.5, le=600.0)
    history_s: float = Field(default=10.0, ge=0.0, le=600.0)
    welch_segment_s: float = Field(default=10.0, ge=2.0, le=600.0)
    nfft: int = Field(default=2048, ge=64, le=1 << 16)
    max_gap_s: float = Field(default=1.0, gt=0.0, le=60.0)
    min_fps: float = Field(default=5.0, gt=0.0, le=1000.0)
    max_fps: float = Field(
        default=120.0,
        ge=10.0,
        le=1000.0,
        description="samples closer than 1/max_fps are left out; bounds buffers and grids",
    )

    @model_validator(mode="after")
    def _rates(self) -> WindowConfig:
        if self.min_fps > self.max_fps:
            raise ValueError("min_fps must not exceed max_fps")
        return self


class SqiConfig(_Strict):
    """Weights of paper Eq. (3): SQI = w_f(1-SF) + w_p·min(1, P/p_scale) + w_a·R_ac."""

    w_flatness: float = Field(default=0.3, ge=0.0, le=1.0)
    w_prominence: float = Field(default=0.4, ge=0.0, le=1.0)
    w_autocorr: float = Field(default=0.3, ge=0.0, le=1.0)
    prominence_scale: float = Field(default=10.0, gt=0.0, le=1000.0)
    spectrum: Literal["topk", "top1"] = Field(
        default="topk",
        description="top1 = the paper's single strongest signal; see rrmon.signal.sqi",
    )
    min_coverage: float = Field(
        default=0.5, ge=0.0, le=1.0, description="0 = paper only; see rrmon.signal.sqi.coverage"
    )
    gates: Literal["rrmon", "paper"] = Field(
        default="rrmon",
        description="paper = a window is judged by the paper's gates alone (Table III's SQI, "
        "flatness and prominence); rrmon's own window gates (noise_floor, below_band, "
        "slower_motion, displacement_noise) are skipped; --config paper sets it",
    )


class RateConfig(_Strict):
    """Window rate and harmonic disambiguation (paper §III-E)."""

    harmonic_power_ratio: float = Field(default=0.3, gt=0.0, le=1.0)
    cross_window_tolerance: float = Field(
        default=0.15, gt=0.0, le=0.5, description="relative tolerance of the ≈2×/≈3× test"
    )
    cross_window_support: float = Field(
        default=0.1, ge=0.0, le=1.0, description="subharmonic power needed, share of peak"
    )
    horizon_s: float = Field(default=60.0, gt=0.0, le=86_400.0, description="live rolling RR")
    ok_tolerance_bpm: float = Field(
        default=2.0,
        gt=0.0,
        le=15.0,
        description="status ok only where the rate's 90 % half-width is within this "
        "(BPM), else uncertain (issue 31)",
    )


class BreathingConfig(_Strict):
    """Breathing, apnea and hypopnea from the signal's amplitude (beyond the paper).

    The AASM scoring rule mapped onto video (see ``rrmon.breathing.presence``): an apnea is a drop
    of the excursion by at least ``1 - apnea_ratio`` (90 %) for ``min_event_s``; a
    hypopnea a drop of at least ``1 - hypopnea_ratio`` (30 %) for as long.
    """

    apnea_ratio: float = Field(default=0.1, gt=0.0, lt=1.0, description="AASM: drop >= 90 %")
    hypopnea_ratio: float = Field(default=0.7, gt=0.0, lt=1.0, description="AASM: drop >= 30 %")
    resume_ratio: float = Field(
        default=0.5, gt=0.0, lt=1.0, description="an apnea ends above this share of baseline"
    )
    min_event_s: float = Field(default=10.0, gt=0.0, le=600.0, description="AASM: >= 10 s")
    resume_s: float = Field(default=3.0, ge=0.0, le=60.0, description="held before it ends")
    baseline_s: float = Field(
        default=120.0, gt=0.0, le=3600.0, description="AASM pre-event baseline: last 2 min"
    )
    smooth_s: float = Field(default=4.0, gt=0.0, le=30.0, description="envelope smoothing")
    floor_ratio: float = Field(
        default=2.0,
        ge=1.0,
        le=100.0,
        description="against a baseline: an envelope within this many noise floors is none",
    )
    snr_absent: float = Field(
        default=1.5,
        ge=0.1,
        le=1000.0,
        description="without a baseline: 3/4 of the chest blocks' power / floor below this: absent",
    )
    min_excursion_mm: float = Field(
        default=1.0,
        gt=0.0,
        le=50.0,
        description="the weakest normal breathing, as chest displacement in the image plane "
        "(rrmon.breathing.detectability): a quarter of the 4 mm low end of chest "
        "excursion",
    )
    detect_snr: float = Field(
        default=4.0,
        ge=1.0,
        le=1000.0,
        description="in-band power over the noise floor at which breathing is plainly seen",
    )
    transition_fraction: float = Field(
        default=0.5, gt=0.0, le=1.0, description="share of a window without breathing: no rate"
    )
    gate: bool = Field(
        default=True, description="windows without breathing give no rate; false = paper"
    )

    @model_validator(mode="after")
    def _ordered(self) -> BreathingConfig:
        if not self.apnea_ratio < self.resume_ratio <= self.hypopnea_ratio:
            raise ValueError("need apnea_ratio < resume_ratio <= hypopnea_ratio")
        return self


class EgoMotionConfig(_Strict):
    """The camera's own motion and the gate it sets (beyond the paper; ``rrmon.motion.camera``).

    The motion is measured on a gray copy ``width_px`` wide, from up to ``max_features``
    corners outside the people's boxes grown by ``mask_margin``. A window whose chest
    the camera moved by more than ``moving_fraction`` of the frame width (rms) is a
    moving window, judged by the camera gates (``rrmon.breathing.gates``); where the robot
    publishes its IMU or odometry, also one whose motion would move the chest's image that
    far at the focal length of a camera of ``hfov_deg`` (``rrmon.motion.platform``).
    """

    enabled: bool = Field(default=True, description="measure the camera's motion; false = paper")
    width_px: int = Field(default=320, ge=64, le=1920, description="width of the gray copy")
    max_features: int = Field(default=120, ge=20, le=2000, description="corners tracked")
    mask_margin: float = Field(
        default=0.25, ge=0.0, le=2.0, description="person box growth before the scene"
    )
    max_fps: float = Field(
        default=15.0,
        ge=1.0,
        le=1000.0,
        description="the motion is measured at most this often; the frames between carry "
        "it on at its last velocity (a 30 fps camera: every other frame)",
    )
    moving_fraction: float = Field(
        default=5e-4,
        gt=0.0,
        le=0.1,
        description="rms camera displacement at the chest, as a share of the frame width, "
        "above which a window is moving (0.32 px at 640, 0.96 px at 1080p)",
    )
    follow_torso: bool = Field(
        default=True,
        description="once the camera has moved the chest's blocks, they also follow the "
        "subject's own motion beyond the camera's (parallax, a shift; rrmon.motion.torso)",
    )
    max_explained: float = Field(
        default=0.9,
        gt=0.0,
        le=1.0,
        description="moving: no rate where the camera's motion explains this share of the "
        "chest's in-band power",
    )
    max_lost: float = Field(
        default=0.1,
        ge=0.0,
        le=1.0,
        description="moving: no rate where more than this share of frames has no estimate",
    )
    max_zoom_pct: float = Field(
        default=10.0,
        gt=0.0,
        le=100.0,
        description="the chest ROI is redrawn past this zoom; a moving window with more "
        "gives no rate (its blocks changed)",
    )
    max_turn_deg: float = Field(
        default=3.0,
        gt=0.0,
        le=90.0,
        description="the same for the camera's rotation",
    )
    hfov_deg: float = Field(
        default=70.0,
        gt=1.0,
        lt=179.0,
        description="the camera's horizontal field of view, for its focal length where no "
        "CameraInfo gives it (the IMU/odometry gate, rrmon.motion.platform)",
    )


PosePass = Literal["upright", "rotated_90", "rotated_180", "rotated_270", "crop_x2", "crop_x3"]


# Detection on a short temporal mean of frames (beyond the paper): the sensor noise of the
# dim, high-gain cameras is white in time, a casualty nearly still over a third of a
# second, so the mean of that many frames shows the person with √N less noise
# (`benchmarks/accuracy.py`: NIR at 8 m found by no single frame, found on the mean).
DETECT_AVERAGE_S: dict[Modality, float] = {
    Modality.RGB: 0.0,
    Modality.NIR: 0.33,
    Modality.THERMAL: 0.0,
    Modality.LOWLIGHT: 0.33,
}
MAX_AVERAGE_FRAMES = 16  # frames kept for the mean: 16 × 6 MB at 1080p at the most


class PoseConfig(_Strict):
    """Person and keypoint detection (paper §III-B)."""

    model: str | None = Field(default=None, description="path or name; None = bundled n")
    device: str = "cpu"
    imgsz: int = Field(default=640, ge=32, le=4096)
    min_person_conf: float = Field(default=0.25, ge=0.0, le=1.0)
    min_keypoint_conf: float = Field(default=0.3, ge=0.0, le=1.0)
    redetect_s: float = Field(default=10.0, ge=0.0, le=3600.0, description="0 = never")
    people: Literal["one", "all"] = Field(
        default="one", description="one = the subject (largest box × confidence); all = everyone"
    )
    max_people: int = Field(default=8, ge=1, le=64, description="people tracked with all")
    average_s: dict[Modality, float] = Field(
        default_factory=lambda: dict(DETECT_AVERAGE_S),
        description="per modality: pose runs on the mean of this many seconds of frames "
        "(0 = the frame itself); dim, high-gain cameras' noise hides a far person",
    )
    roi_move_iou: float = Field(
        default=0.5, ge=0.0, le=1.0, description="re-anchor the ROI when IoU falls below"
    )
    chest_fraction: float = Field(
        default=0.6, gt=0.1, le=1.0, description="share of shoulder→hip span that is chest"
    )
    lateral_margin: float = Field(default=0.1, ge=0.0, le=1.0)
    torso_ratio: float = Field(
        default=1.3, gt=0.2, le=5.0, description="shoulder→hip length / shoulder width"
    )
    passes: tuple[PosePass, ...] = Field(
        default=("upright", "rotated_90", "rotated_270", "crop_x2"),
        min_length=1,
        description="detection passes tried in order until one gives a chest ROI",
    )
    motion_map_s: float = Field(
        default=15.0,
        ge=0.0,
        le=120.0,
        description="seconds of motion before the pose-free motion map proposes an ROI; 0 = off",
    )

    @model_validator(mode="after")
    def _average_every_modality(self) -> PoseConfig:
        for m, v in self.average_s.items():
            if not 0.0 <= v <= 5.0:
                raise ValueError(f"average_s for {m} must be between 0 and 5 seconds, got {v}")
        _complete_modalities(self.average_s, DETECT_AVERAGE_S)
        return self


class PulseConfig(_Strict):
    """Heart rate from the skin the cameras see (issue 32; ``rrmon.pulse``).

    On by default wherever the modality allows (thermal gives ``not_measurable``). Each
    tracked subject's face (or the fixed ROI) is measured every frame; a ``window_s``
    window every ``hop_s`` is judged by the pulse stage's gates
    (``rrmon.pulse.window.PulseSettings`` holds the thresholds). ``vibration_hz``: the
    platform's own known vibration frequencies (a gait, a motor), whose harmonics and
    aliases a pulse peak must not sit on; the camera's measured motion frequency of the
    breathing window is added to them where it is measured.
    """

    enabled: bool = Field(default=True, description="measure heart rate; false = breathing only")
    window_s: float = Field(
        default=10.0, ge=5.0, le=60.0, description="heart-rate window (the DTC scores 10 s)"
    )
    hop_s: float = Field(default=1.0, ge=0.2, le=30.0, description="one window every hop_s")
    vibration_hz: tuple[float, ...] = Field(
        default=(), description="the platform's own vibration frequencies (Hz)"
    )

    @model_validator(mode="after")
    def _check(self) -> PulseConfig:
        for f in self.vibration_hz:
            if not 0.0 < f <= 1000.0:
                raise ValueError(f"vibration_hz must be 0–1000 Hz, got {f}")
        return self


class Profile(_Strict):
    """Everything that parameterises one run: platform, cameras, thresholds, method."""

    platform: str = "generic"
    description: str = ""
    modalities: tuple[Modality, ...] = tuple(Modality)
    selection: Selection = Selection()
    thresholds: dict[Modality, Thresholds]
    signal: SignalConfig = SignalConfig()
    window: WindowConfig = WindowConfig()
    sqi: SqiConfig = SqiConfig()
    rate: RateConfig = RateConfig()
    breathing: BreathingConfig = BreathingConfig()
    pose: PoseConfig = PoseConfig()
    ego: EgoMotionConfig = EgoMotionConfig()
    pulse: PulseConfig = PulseConfig()

    @model_validator(mode="after")
    def _complete(self) -> Profile:
        missing = [m.value for m in self.modalities if m not in self.thresholds]
        if missing:
            raise ValueError(f"thresholds missing for modalities: {', '.join(missing)}")
        return self

    def thresholds_for(self, modality: Modality) -> Thresholds:
        """The SQI gates for ``modality`` on this platform."""
        if modality not in self.thresholds:
            raise ConfigError(
                f"platform '{self.platform}' has no thresholds for modality '{modality}'"
            )
        return self.thresholds[modality]


def _deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


CONFIG_MAX_BYTES = 1 << 20  # a configuration file is settings: 1 MiB is far beyond any


def _read_yaml(text: str, origin: str) -> dict[str, Any]:
    data = read_yaml(text, origin)[0] or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: expected a mapping of settings at the top level")
    return data


def _locate(loc: tuple[int | str, ...]) -> tuple[type[BaseModel] | None, FieldInfo | None]:
    """The model holding the last part of a validation error's ``loc``, and its field."""
    ann: Any = Profile
    parent: type[BaseModel] | None = None
    info: FieldInfo | None = None
    for part in loc:
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            parent, info = ann, ann.model_fields.get(str(part))
            ann = info.annotation if info else None
        elif get_origin(ann) is dict:  # thresholds: the key is a modality
            parent, info, ann = None, None, get_args(ann)[1]
        else:
            return None, None
    return parent, info


_BOUNDS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
_RANGE_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal")


def _describe(exc: ValidationError, origin: str) -> str:
    lines = []
    for err in exc.errors():
        field = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        parent, info = _locate(err["loc"])
        if err["type"] == "extra_forbidden":
            msg = "unknown setting"
            if parent is not None:
                msg += f"; allowed: {', '.join(parent.model_fields)}"
        elif err["type"] in (*_RANGE_ERRORS, "finite_number"):
            bounds = [
                f"{sym} {getattr(m, attr):g}"
                for m in (info.metadata if info else [])
                for attr, sym in _BOUNDS
                if getattr(m, attr, None) is not None
            ]
            if bounds:
                msg += f" (allowed: {' and '.join(bounds)})"
        lines.append(f"{field}: {msg}")
    return f"{origin}: " + "; ".join(lines)


def load_profile(
    platform: str = "generic",
    config_file: Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> Profile:
    """Load a platform profile, then apply a user YAML file and explicit overrides.

    Raises ``ConfigError`` naming the offending field and the allowed values.
    """
    if platform not in PLATFORMS:
        raise ConfigError(f"unknown platform '{platform}'; choose one of {', '.join(PLATFORMS)}")
    text = resources.files("rrmon.profiles").joinpath(f"{platform}.yaml").read_text()
    data = _read_yaml(text, f"profile {platform}")
    origin = f"profile {platform}"
    if config_file is not None and not Path(config_file).exists() and str(config_file) in OVERLAYS:
        text = resources.files("rrmon.profiles").joinpath(f"{config_file}.yaml").read_text()
        data = _deep_merge(data, _read_yaml(text, f"--config {config_file}"))
        origin = f"profile {platform} with --config {config_file}"
    elif config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"{path}: configuration file not found")
        if path.stat().st_size > CONFIG_MAX_BYTES:
            raise ConfigError(
                f"{path}: {path.stat().st_size:,} bytes is not a configuration file "
                f"(at most {CONFIG_MAX_BYTES:,}); give the YAML file of settings"
            )
        data = _deep_merge(data, _read_yaml(path.read_text(), str(path)))
        origin = str(path)
    if overrides:
        data = _deep_merge(data, overrides)
    try:
        return Profile.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_describe(exc, origin)) from None
