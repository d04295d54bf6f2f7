"""Domain randomisation and the tuning / held-out split of simulator seeds (issue 21).

A rule tuned on one renderer can lock onto that renderer: one photograph, one room, one
garment, one noise level, one encoder setting. ``Variation`` changes what a session
looks like without changing its geometry or breathing, and ``draw`` picks one from the
seed:

* the subject: every usable person photograph that ships in an installed package
  (``SUBJECTS``; see ``rrmon.simulate.person`` for their measured keypoints);
* the garment (``GARMENTS``): as photographed, a low-texture dark one (little for block
  motion to follow), or a patterned one (stripes, checks, dots: strong texture), drawn
  in the body's own pixels so that it moves with the chest;
* the room (``ROOMS``, ``rrmon.simulate.background.Room``): wall and floor colours,
  wall pattern and texture, tile size;
* H.264 compression from near-lossless to heavy (CRF 10–35; the default is 18);
* sensor noise ±50 % around each modality's model (``rrmon.simulate.sensors``);
* defocus: a Gaussian blur of 0.5–2 px on half of the sessions;
* uneven lighting: vignetting, a side light or a smooth random gain field (visible and
  NIR cameras; a thermal image does not see light).

Seeds are split into ``tune`` and ``heldout`` by ``split_of`` (a hash of the seed), and
each split draws from its own subjects, rooms and garments, so no subject, room or
garment of one split appears in the other: thresholds are chosen on ``tune``, and
``heldout`` measures what they do on a scene they were not chosen on.

Person photographs (``rrmon/simulate/photos``, ultralytics' two sample images; bus.jpg:
two full-length people usable, two cut by the frame edge or seen side-on with
shoulders and hips under 0.3 confidence; zidane.jpg: two people cut at the hips), and
matplotlib's ``grace_hopper.jpg`` (a portrait without hips, which the simulator
cannot scale: rejected). No other installed package ships photographs of people.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import cv2
import numpy as np

from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.simulate.background import ROOMS
from rrmon.simulate.cameras import Camera
from rrmon.simulate.scene import Placement, covered
from rrmon.simulate.sensors import GAMMA, Layers

SPLITS = ("tune", "heldout")
SUBJECTS = {"tune": ("bus.jpg", "zidane.jpg#0"), "heldout": ("bus.jpg#2", "zidane.jpg")}
ROOM_SPLIT = {"tune": ("plaster", "blue-brick", "green-stripes"),
              "heldout": ("white-panels", "red-brick", "concrete")}  # fmt: skip
LIGHTINGS = ("even", "vignette", "side", "field")
CRF_RANGE = (10, 35)
NOISE_RANGE = (0.5, 1.5)
DEFOCUS_RANGE = (0.5, 2.0)  # px of Gaussian σ at 640 px width, scaled with the width
LIGHT_RANGE = (0.2, 0.6)


@dataclass(frozen=True, slots=True)
class Garment:
    """What the subject wears below the neck (skin stays as photographed).

    ``kind``: ``plain`` (one colour, the photo's shading kept at ``shading``),
    ``stripes``, ``checks`` or ``dots`` (``colour`` on ``ground``, ``period_mm`` apart).
    """

    kind: str
    colour: tuple[float, float, float]
    ground: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period_mm: float = 0.0
    shading: float = 0.25


GARMENTS: dict[str, Garment] = {
    # tune
    "black-plain": Garment("plain", (0.06, 0.06, 0.07), shading=0.15),
    "red-stripes": Garment("stripes", (0.75, 0.12, 0.1), (0.92, 0.9, 0.85), 60.0),
    "grey-checks": Garment("checks", (0.25, 0.25, 0.28), (0.7, 0.7, 0.72), 50.0),
    # heldout
    "navy-plain": Garment("plain", (0.05, 0.07, 0.16), shading=0.15),
    "green-dots": Garment("dots", (0.9, 0.85, 0.3), (0.12, 0.3, 0.15), 45.0),
    "blue-stripes": Garment("stripes", (0.1, 0.2, 0.6), (0.85, 0.87, 0.9), 35.0),
}
GARMENT_SPLIT = {"tune": ("black-plain", "red-stripes", "grey-checks"),
                 "heldout": ("navy-plain", "green-dots", "blue-stripes")}  # fmt: skip
OWN = "own"  # the garment as photographed: the subject's, so split with the subject


@dataclass(frozen=True, slots=True)
class Variation:
    """How a session deviates from the simulator's default look (defaults: none).

    Attributes
    ----------
    garment:
        ``own`` (as photographed) or a name of ``GARMENTS``.
    room:
        A name of ``rrmon.simulate.background.ROOMS``, or ``None`` for the default room.
    crf:
        x264 constant rate factor (``None``: the encoder's default, 18).
    noise_scale:
        Multiplier of the sensor noise σ of ``rrmon.simulate.sensors``.
    defocus_px:
        Gaussian σ (pixels) of the optics' blur, 0 for sharp.
    lighting, light_strength:
        ``even``, ``vignette``, ``side`` or ``field`` and how far the light falls off
        (0–0.9: the darkest part gets ``1 − strength`` of the light).
    """

    garment: str = OWN
    room: str | None = None
    crf: int | None = None
    noise_scale: float = 1.0
    defocus_px: float = 0.0
    lighting: str = "even"
    light_strength: float = 0.0

    def validated(self) -> Variation:
        """This variation, checked; raises ``UsageError``."""
        if self.garment != OWN and self.garment not in GARMENTS:
            names = ", ".join((OWN, *GARMENTS))
            raise UsageError(f"unknown garment {self.garment!r}; one of {names}")
        if self.room is not None and self.room not in ROOMS:
            raise UsageError(f"unknown room {self.room!r}; one of {', '.join(ROOMS)}")
        if self.crf is not None and not 0 <= self.crf <= 51:
            raise UsageError(f"crf must be 0–51, got {self.crf}")
        if not 0.0 < self.noise_scale <= 4.0:
            raise UsageError(f"noise_scale must be in (0, 4], got {self.noise_scale:g}")
        if not 0.0 <= self.defocus_px <= 5.0:
            raise UsageError(f"defocus_px must be 0–5, got {self.defocus_px:g}")
        if self.lighting not in LIGHTINGS or not 0.0 <= self.light_strength <= 0.9:
            raise UsageError(f"lighting must be one of {', '.join(LIGHTINGS)} with strength 0–0.9")
        return self

    def dress(self, placements: list[Placement], camera: Camera, seed: int) -> list[Placement]:
        """The placements with the garment and the defocused matte applied."""
        out = []
        for k, p in enumerate(placements):
            rgb, alpha = p.rgb, p.alpha
            if self.garment != OWN:
                rgb = wear(rgb, alpha, p, GARMENTS[self.garment], camera.focal_px, seed + k)
            if self.defocus_px > 0:
                alpha = cv2.GaussianBlur(alpha, (0, 0), self._sigma(camera))
            out.append(p if rgb is p.rgb and alpha is p.alpha else replace(p, rgb=rgb, alpha=alpha))
        return out

    def layers(self, layers: Layers, camera: Camera, seed: int) -> Layers:
        """The sensor's static images under this variation's light, optics and noise."""
        images = [layers.background, *(img for img, _ in layers.people)]
        lit = camera.modality != Modality.THERMAL  # a thermal image does not see light
        if self.lighting != "even" and self.light_strength > 0 and lit:
            w, h = camera.width, camera.height
            field = light_field(self.lighting, self.light_strength, w, h, seed)
            level = field ** (1.0 / GAMMA)  # light is linear, pixels are gamma-encoded
            images = [_u8(img * (level if img.ndim == 2 else level[..., None])) for img in images]
        if self.defocus_px > 0:
            s = self._sigma(camera)
            images = [cv2.GaussianBlur(img, (0, 0), s) for img in images]
        alphas = [alpha for _, alpha in layers.people]
        people = tuple(zip(images[1:], alphas, strict=True))
        noise = layers.noise_map * np.float32(self.noise_scale)
        return Layers(images[0], people, noise, layers.gain)

    def _sigma(self, camera: Camera) -> float:
        return self.defocus_px * camera.width / 640.0


def _u8(img: np.ndarray) -> np.ndarray:
    return np.clip(img.astype(np.float32) + 0.5, 0, 255).astype(np.uint8)


def light_field(kind: str, strength: float, width: int, height: int, seed: int) -> np.ndarray:
    """H×W relative illuminance (≤ 1, darkest ``1 − strength``) of an uneven light."""
    rng = np.random.default_rng([seed, 131])
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    u, v = xs / width - 0.5, ys / height - 0.5
    if kind == "vignette":
        shape = u**2 + v**2
    elif kind == "side":  # a lamp off to one side: falls off across the picture
        side = rng.choice([-1.0, 1.0])
        shape = 0.5 - side * u + 0.15 * rng.uniform(-1, 1) * v
    elif kind == "field":  # smooth blotches of light and shade
        coarse = rng.standard_normal((4, 6)).astype(np.float32)
        shape = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    else:
        return np.ones((height, width), np.float32)
    shape = (shape - shape.min()) / max(float(np.ptp(shape)), 1e-6)
    return (1.0 - strength * shape).astype(np.float32)


def wear(
    rgb: np.ndarray, alpha: np.ndarray, p: Placement, g: Garment, focal_px: float, seed: int
) -> np.ndarray:
    """``rgb`` with the body dressed in garment ``g`` except the head and the hands.

    The head and the hands are what ``rrmon.simulate.scene.covered`` leaves bare. The
    pattern is laid out in the subject's pixels (``period_mm`` at the subject's
    distance), so it moves with the breathing warp; the photo's own shading (folds,
    light) is kept at ``g.shading`` of its contrast.
    """
    h, w = alpha.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    cloth = covered(p, xs, ys)
    cloth &= alpha > 0.02
    cloth_f = cv2.GaussianBlur(cloth.astype(np.float32), (0, 0), 1.0)
    luma = rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    ref = float(np.median(luma[cloth])) if cloth.any() else 0.5
    shade = 1.0 + g.shading * (luma / max(ref, 1e-3) - 1.0)
    px_mm = focal_px / p.distance_m * 1e-3
    period = max(2.0, g.period_mm * px_mm)
    phase = np.random.default_rng([seed, 132]).uniform(0, period, 2)
    cx, cy = xs + phase[0], ys + phase[1]
    if g.kind == "stripes":
        on = np.mod(cy, period) < period / 2
    elif g.kind == "checks":
        on = (np.mod(cx, period) < period / 2) ^ (np.mod(cy, period) < period / 2)
    elif g.kind == "dots":
        dx, dy = np.mod(cx, period) - period / 2, np.mod(cy, period) - period / 2
        on = dx**2 + dy**2 < (0.3 * period) ** 2
    else:
        on = np.ones_like(alpha, bool)
    colour = np.where(on[..., None], np.float32(g.colour), np.float32(g.ground))
    colour = cv2.GaussianBlur(colour.astype(np.float32), (0, 0), 0.5)  # printed, not aliased
    dressed = np.clip(colour * shade[..., None], 0.0, 1.0)
    m = cloth_f[..., None]
    return (m * dressed + (1.0 - m) * rgb).astype(np.float32)


def _unit(seed: int, tag: str) -> float:
    """A uniform number in [0, 1) from the seed and a tag (stable across versions)."""
    digest = hashlib.sha256(f"rrmon-split/{tag}/{seed}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def split_of(seed: int) -> str:
    """The split a seed belongs to: ``tune`` or ``heldout`` (about half each)."""
    return SPLITS[int(_unit(seed, "split") >= 0.5)]


def seeds(split: str, count: int, start: int = 0) -> list[int]:
    """The first ``count`` seeds from ``start`` on that belong to ``split``."""
    if split not in SPLITS:
        raise UsageError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    out, s = [], start
    while len(out) < count:
        if split_of(s) == split:
            out.append(s)
        s += 1
    return out


def draw(seed: int) -> tuple[str, Variation]:
    """The subject photograph and the variation of a session, from its seed's split."""
    split = split_of(seed)
    rng = np.random.default_rng([seed, 130])
    person = str(rng.choice(SUBJECTS[split]))
    garment = str(rng.choice([OWN, *GARMENT_SPLIT[split]]))
    room = str(rng.choice(ROOM_SPLIT[split]))
    crf = int(rng.integers(CRF_RANGE[0], CRF_RANGE[1] + 1))
    noise = float(rng.uniform(*NOISE_RANGE))
    defocus = float(rng.uniform(*DEFOCUS_RANGE)) if rng.random() < 0.5 else 0.0
    lighting = str(rng.choice(LIGHTINGS))
    strength = float(rng.uniform(*LIGHT_RANGE)) if lighting != "even" else 0.0
    return person, Variation(garment, room, crf, round(noise, 3), round(defocus, 3), lighting,
                             round(strength, 3))  # fmt: skip
