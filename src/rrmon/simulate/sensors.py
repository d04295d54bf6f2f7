"""How each modality's sensor turns the scene into 8-bit pixels (paper §III-A).

* RGB: auto-exposure to a mid-grey target down to the illuminance at which gain is
  at its maximum; below that the picture darkens as (E/E_sat)^(1/2.2) and gain noise
  grows. Dark environments therefore push the mean brightness B under the paper's
  RGB threshold of 60 (indoors, "dim": ~35) or near zero (outdoors at night).
* Low-light: far more sensitive with a compressive response, so dark scenes stay
  visible but very dark, with strong gain noise; monochrome output.
* NIR: monochrome; six 850 nm LEDs beside the lens light the scene with irradiance
  falling as 1/z² with depth z and a cos⁴ beam profile; lens vignetting cos⁴. The
  subject at 2 m is bright, at 8 m barely above the noise (paper §V-B). Ambient NIR
  (sunlight) adds where the environment is lit.
* Thermal: white-hot temperature image through plateau histogram equalisation (the
  AGC of FLIR cores), so the warm body spreads over many grey levels; the FLIR C5's
  160×120 detector is upsampled to the 640×480 output, which blurs the picture
  (applied per frame in ``render``).

The values chosen per environment (illuminance, ambient NIR) are typical, not from
the paper, which names the four conditions but does not measure them (§IV).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from rrmon.config import Modality
from rrmon.simulate.background import Background
from rrmon.simulate.cameras import Camera
from rrmon.simulate.scene import Placement


@dataclass(frozen=True, slots=True)
class Environment:
    """Scene light of one of the paper's four conditions (§IV)."""

    name: str
    lux: float
    outdoor: bool
    daylight: bool
    nir_ambient: float  # ambient 850 nm light relative to the LEDs' at 2 m
    lights_off: str  # the environment this one becomes when the light goes off


ENVIRONMENTS: dict[str, Environment] = {
    e.name: e
    for e in (
        Environment("indoor-lit", 300.0, False, True, 0.15, "indoor-dark"),
        Environment("indoor-dark", 2.0, False, True, 0.0, "indoor-dark"),
        Environment("outdoor-lit", 20000.0, True, True, 1.5, "outdoor-dark"),
        Environment("outdoor-dark", 0.05, True, False, 0.0, "outdoor-dark"),
    )
}


@dataclass(frozen=True, slots=True)
class Response:
    """Auto-exposure of a visible-light sensor (RGB, low-light)."""

    target: float  # mean display level when fully exposed
    lux_sat: float  # below this the gain is at its maximum
    lux_base: float  # above this the gain is at its minimum
    gamma: float  # display = linear ** (1 / gamma)

    def level(self, lux: np.ndarray | float) -> np.ndarray:
        """Display brightness factor (≤ 1) at illuminance ``lux`` after auto-exposure."""
        return np.minimum(1.0, np.asarray(lux) / self.lux_sat) ** (1.0 / self.gamma)

    def noise_factor(self, lux: np.ndarray | float) -> np.ndarray:
        """Gain noise multiplier: sqrt of the gain relative to base gain."""
        gain = self.lux_base / np.clip(np.asarray(lux), self.lux_sat, self.lux_base)
        return np.sqrt(gain)


RESPONSES = {
    Modality.RGB: Response(target=115.0, lux_sat=25.0, lux_base=500.0, gamma=2.2),
    Modality.LOWLIGHT: Response(target=100.0, lux_sat=15.0, lux_base=200.0, gamma=4.0),
}
NIR_LEVEL_AT_2M = 1.2  # display level (share of 255) of a white target at 2 m
NIR_MAX_MEAN = 150.0  # the NIR camera shortens exposure above this mean level
THERMAL_NETD_C = 0.06
SKIN_C, CLOTHING_C = 34.5, 31.0


@dataclass(frozen=True, slots=True)
class Layers:
    """Static 8-bit images of the subject and background as the sensor shows them.

    ``person`` and ``background`` are H×W×3 (RGB) or H×W (monochrome) uint8; the
    frame is ``alpha·person + (1 − alpha)·background``. ``noise`` is the temporal
    noise σ in display levels under the starting light.
    """

    person: np.ndarray
    background: np.ndarray
    alpha: np.ndarray
    noise: float

    @property
    def composite(self) -> np.ndarray:
        a = self.alpha if self.person.ndim == 2 else self.alpha[..., None]
        mix = a * self.person.astype(np.float32) + (1.0 - a) * self.background
        return np.clip(mix + 0.5, 0, 255).astype(np.uint8)


def _luma(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.299, 0.587, 0.114], np.float32)


def _u8(img: np.ndarray) -> np.ndarray:
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def _fabric(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Fine static surface texture (±4 %): the weave and folds a photo upscaled loses."""
    tex = rng.standard_normal(shape).astype(np.float32)
    return 1.0 + 0.04 * cv2.GaussianBlur(tex, (0, 0), 0.8) / 0.35


def _off_axis(camera: Camera) -> np.ndarray:
    """Angle (radians) of each pixel's ray from the optical axis."""
    h, w = camera.height, camera.width
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    r = np.hypot(xs - w / 2.0, ys - h / 2.0)
    return np.arctan(r / camera.focal_px)


def _visible(
    modality: Modality, p: Placement, bg: Background, camera: Camera, env: Environment, seed: int
) -> Layers:
    resp = RESPONSES[modality]
    fabric = _fabric(np.random.default_rng([seed, 21]), p.alpha.shape)
    person = p.rgb * fabric[..., None]
    back = bg.rgb
    if modality == Modality.LOWLIGHT:
        person, back = _luma(person), _luma(back)
    a = p.alpha if person.ndim == 2 else p.alpha[..., None]
    mean = float(np.mean(a * person + (1.0 - a) * back))
    scale = resp.target * float(resp.level(env.lux)) / max(mean, 1e-3)
    noise = camera.read_noise * float(resp.noise_factor(env.lux))
    return Layers(_u8(person * scale), _u8(back * scale), p.alpha, noise)


def _nir(
    p: Placement, bg: Background, camera: Camera, env: Environment, seed: int, distance_m: float
) -> Layers:
    fabric = _fabric(np.random.default_rng([seed, 21]), p.alpha.shape)
    refl_p = 0.3 + 0.6 * np.power(_luma(p.rgb), 0.7) * fabric
    refl_b = 0.2 + 0.6 * _luma(bg.rgb)
    phi = _off_axis(camera)
    beam = np.cos(phi) ** 4
    vignette = np.cos(phi) ** 4
    led_p = (2.0 / distance_m) ** 2 * beam
    led_b = (2.0 / np.maximum(bg.depth, 0.3)) ** 2 * beam
    person = 255.0 * NIR_LEVEL_AT_2M * refl_p * (led_p + env.nir_ambient) * vignette
    back = 255.0 * NIR_LEVEL_AT_2M * refl_b * (led_b + env.nir_ambient) * vignette
    mean = float(np.mean(p.alpha * person + (1.0 - p.alpha) * back))
    scale = min(1.0, NIR_MAX_MEAN / max(mean, 1e-3))
    return Layers(_u8(person * scale), _u8(back * scale), p.alpha, camera.read_noise)


def _thermal(p: Placement, bg: Background, camera: Camera, seed: int) -> Layers:
    rgb8 = _u8(p.rgb * 255.0)
    ycrcb = cv2.cvtColor(rgb8, cv2.COLOR_RGB2YCrCb)
    skin = cv2.inRange(ycrcb, (40, 135, 85), (250, 180, 135)).astype(np.float32) / 255.0
    skin = cv2.GaussianBlur(skin, (0, 0), 1.5)
    tex = cv2.GaussianBlur(
        np.random.default_rng([seed, 22]).standard_normal(skin.shape).astype(np.float32),
        (0, 0),
        2.0,
    )
    t_person = CLOTHING_C + (SKIN_C - CLOTHING_C) * skin + 0.8 * tex
    t_scene = p.alpha * t_person + (1.0 - p.alpha) * bg.temperature
    counts, edges = np.histogram(t_scene, bins=256)
    counts = np.minimum(counts, 4.0 * counts.mean())  # plateau
    cdf = np.concatenate([[0.0], np.cumsum(counts)]) / counts.sum()
    person = 255.0 * np.interp(t_person, edges, cdf)
    back = 255.0 * np.interp(bg.temperature, edges, cdf)
    lo, hi = np.percentile(t_scene, [1.0, 99.5])
    noise = math.hypot(camera.read_noise, THERMAL_NETD_C * 255.0 / max(float(hi - lo), 2.0))
    return Layers(_u8(person), _u8(back), p.alpha, noise)


def sensor_layers(
    camera: Camera,
    placement: Placement,
    background: Background,
    env: Environment,
    distance_m: float,
    seed: int,
) -> Layers:
    """The static subject and background images for ``camera`` in ``env``."""
    if camera.modality == Modality.NIR:
        return _nir(placement, background, camera, env, seed, distance_m)
    if camera.modality == Modality.THERMAL:
        return _thermal(placement, background, camera, seed)
    return _visible(camera.modality, placement, background, camera, env, seed)


def light_track(
    camera: Camera,
    env: Environment,
    times: np.ndarray,
    lights_off_at: float | None,
    distance_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame brightness gain (relative to the static layers) and noise multiplier.

    When the light goes off at ``lights_off_at`` the scene illuminance drops within
    0.3 s to that of ``env.lights_off``; visible-light cameras then raise their gain
    with a 0.7 s auto-exposure lag, up to their maximum. NIR loses only its ambient
    share; thermal does not notice.
    """
    ones = np.ones_like(times)
    if lights_off_at is None or camera.modality == Modality.THERMAL:
        return ones, ones
    dark = ENVIRONMENTS[env.lights_off]
    off = np.clip((times - lights_off_at) / 0.3, 0.0, 1.0)
    if camera.modality == Modality.NIR:
        led = (2.0 / distance_m) ** 2
        amb = env.nir_ambient + (dark.nir_ambient - env.nir_ambient) * off
        return (led + amb) / (led + env.nir_ambient), ones
    resp = RESPONSES[camera.modality]
    log_lux = np.log(env.lux) + (np.log(dark.lux) - np.log(env.lux)) * off
    dt = np.diff(times, prepend=times[0])
    ae = np.empty_like(log_lux)
    state = log_lux[0]
    for i, (target, step) in enumerate(zip(log_lux, dt, strict=True)):
        state += (target - state) * (1.0 - math.exp(-step / 0.7))
        ae[i] = state
    lux, lux_ae = np.exp(log_lux), np.exp(ae)
    # exposure set for lux_ae, scene at lux: linear signal scales with lux / max(lux_ae, sat)
    linear = lux / np.maximum(lux_ae, resp.lux_sat)
    level = np.minimum(1.0, linear) ** (1.0 / resp.gamma)
    gain = level / float(resp.level(env.lux))
    noise = resp.noise_factor(lux_ae) / float(resp.noise_factor(env.lux))
    return gain, noise
