"""Per-frame rendering: breathing warp of the torso, platform shake, light, noise.

Only the thorax region changes from frame to frame, so a frame is the static
composite with that region re-rendered: the subject's layer and matte are warped by
the breathing displacement field (``cv2.remap``) and blended over the background, so
the body's outline moves against the scene as it would. The platform shake moves the
whole picture; it is quantised to quarter pixels so that the static planes can be
shifted once, up front, to each of the 16 sub-pixel phases (integer parts are
slices), while the torso region is re-rendered with the same quantised shift. The
thermal detector's low resolution is applied after the shift, a per-frame lookup
table sets brightness (drift, lights going off) and maps to limited-range luma, and
temporal noise comes from a pre-drawn bank at random offsets, so no full-frame
random numbers are drawn per frame.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rrmon.config import Modality
from rrmon.simulate.cameras import Camera
from rrmon.simulate.scene import Placement, displacement_basis
from rrmon.simulate.sensors import Layers

SHAKE_STEP = 0.25  # px, quantisation of the platform shake
_PAD = 4  # px of margin for shifts; shakes are clipped to ±(_PAD - 1)
_BANK_PAD = 48
_BANK_SCALE = 32.0  # noise bank holds N(0, 1) × this, as int16


def _even_box(box: tuple[int, int, int, int], w: int, h: int) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = box
    x0, y0 = max(0, x0 - x0 % 2), max(0, y0 - y0 % 2)
    x1, y1 = min(w, x1 + x1 % 2), min(h, y1 + y1 % 2)
    return x0, y0, x1, y1


def _phases(plane: np.ndarray) -> list[np.ndarray]:
    """``plane`` padded by _PAD and shifted by every (qx, qy) quarter-pixel phase."""
    padded = cv2.copyMakeBorder(plane, _PAD, _PAD, _PAD, _PAD, cv2.BORDER_REFLECT)
    size = (padded.shape[1], padded.shape[0])
    steps = int(round(1.0 / SHAKE_STEP))
    out = []
    for iy in range(steps):
        for ix in range(steps):
            move = np.float32([[1, 0, ix * SHAKE_STEP], [0, 1, iy * SHAKE_STEP]])
            out.append(
                cv2.warpAffine(
                    padded, move, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
                )
            )
    return out


def _split(s: float) -> tuple[int, int]:
    """Integer part and quarter-pixel phase index of a shift ``s`` (px)."""
    steps = int(round(1.0 / SHAKE_STEP))
    q = int(round(s / SHAKE_STEP))
    return math.floor(q / steps), q % steps


class Renderer:
    """Render frame *i* of one camera's video into an I420 buffer."""

    def __init__(
        self, camera: Camera, placement: Placement, layers: Layers, seed: int, max_rise_mm: float
    ) -> None:
        assert camera.width % 2 == 0 and camera.height % 2 == 0
        self.camera = camera
        self.layers = layers
        self.color = camera.modality == Modality.RGB
        h, w = camera.height, camera.width
        reach = int(np.ceil(max_rise_mm * placement.px_per_mm * 1.5)) + _PAD
        x0, y0, x1, y1 = placement.box(0.005)
        self.region = _even_box((x0 - reach, y0 - reach, x1 + reach, y1 + reach), w, h)
        rx0, ry0, rx1, ry1 = self.region
        self.dx, self.dy = displacement_basis(placement, self.region)
        gy, gx = np.mgrid[0 : ry1 - ry0, 0 : rx1 - rx0].astype(np.float32)
        self.gx, self.gy = gx + _PAD, gy + _PAD

        def crop(img: np.ndarray) -> np.ndarray:
            pad = cv2.copyMakeBorder(img, _PAD, _PAD, _PAD, _PAD, cv2.BORDER_REFLECT)
            return np.ascontiguousarray(pad[ry0 : ry1 + 2 * _PAD, rx0 : rx1 + 2 * _PAD])

        self.person = crop(layers.person)
        self.alpha = crop(layers.alpha)
        self.back = crop(layers.background)
        static = layers.composite
        if self.color:
            i420 = cv2.cvtColor(static, cv2.COLOR_RGB2YUV_I420)
            chroma = _chroma(i420, h, w)
            self.static_y = _phases(np.ascontiguousarray(i420[:h]))
            self.static_uv = [_phases(np.ascontiguousarray(c)) for c in chroma]
        else:
            self.static_y = _phases(static)
        self.buf = np.empty((h * 3 // 2, w), np.uint8)
        self.y = self.buf[:h]
        self.u, self.v = _chroma(self.buf, h, w)
        if not self.color:
            self.u[:] = 128
            self.v[:] = 128
        bank_rng = np.random.default_rng([seed, 41])
        self.rng = np.random.default_rng([seed, 42])
        self.bank = [
            np.rint(bank_rng.standard_normal((h + _BANK_PAD, w + _BANK_PAD)) * _BANK_SCALE).astype(
                np.int16
            )
            for _ in range(3)
        ]
        self.levels = np.arange(256, dtype=np.float32)

    def _noise(self, plane: np.ndarray, sigma: float) -> None:
        h, w = plane.shape
        k = int(self.rng.integers(len(self.bank)))
        oy, ox = (int(v) for v in self.rng.integers(0, _BANK_PAD, 2))
        view = self.bank[k][oy : oy + h, ox : ox + w]
        cv2.addWeighted(plane, 1.0, view, sigma / _BANK_SCALE, 0.0, dst=plane, dtype=cv2.CV_8U)

    @staticmethod
    def _shifted(phases: list[np.ndarray], sx: float, sy: float, out: np.ndarray) -> None:
        (nx, px), (ny, py) = _split(sx), _split(sy)
        src = phases[py * int(round(1.0 / SHAKE_STEP)) + px]
        h, w = out.shape
        out[:] = src[_PAD - ny : _PAD - ny + h, _PAD - nx : _PAD - nx + w]

    def render(
        self, rise_mm: float, shake: tuple[float, float], gain: float, noise: float
    ) -> np.ndarray:
        """The I420 buffer of one frame (reused between calls: copy to keep it).

        ``rise_mm`` is the chest rise, ``shake`` the platform's image shift in pixels
        (clipped to ±3, quantised to SHAKE_STEP), ``gain`` the brightness relative to
        the static layers and ``noise`` the multiplier of the sensor's noise σ.
        """
        lim = _PAD - 1
        sx = SHAKE_STEP * round(float(np.clip(shake[0], -lim, lim)) / SHAKE_STEP)
        sy = SHAKE_STEP * round(float(np.clip(shake[1], -lim, lim)) / SHAKE_STEP)
        rx0, ry0, rx1, ry1 = self.region
        bx, by = self.gx - sx, self.gy - sy
        map_x, map_y = bx - rise_mm * self.dx, by - rise_mm * self.dy
        person = cv2.remap(self.person, map_x, map_y, cv2.INTER_LINEAR)
        alpha = cv2.remap(self.alpha, map_x, map_y, cv2.INTER_LINEAR)
        back = cv2.remap(self.back, bx, by, cv2.INTER_LINEAR)
        region = cv2.blendLinear(person, back, alpha, 1.0 - alpha)
        self._shifted(self.static_y, sx, sy, self.y)
        if self.color:
            rh, rw = ry1 - ry0, rx1 - rx0
            yuv = cv2.cvtColor(region, cv2.COLOR_RGB2YUV_I420)
            self.y[ry0:ry1, rx0:rx1] = yuv[:rh]
            u, v = _chroma(yuv, rh, rw)
            self._shifted(self.static_uv[0], sx / 2.0, sy / 2.0, self.u)
            self._shifted(self.static_uv[1], sx / 2.0, sy / 2.0, self.v)
            self.u[ry0 // 2 : ry1 // 2, rx0 // 2 : rx1 // 2] = u
            self.v[ry0 // 2 : ry1 // 2, rx0 // 2 : rx1 // 2] = v
            cv2.LUT(self.y, _u8(16.0 + (self.levels - 16.0) * gain), dst=self.y)
            chroma = _u8(128.0 + (self.levels - 128.0) * gain)
            cv2.LUT(self.u, chroma, dst=self.u)
            cv2.LUT(self.v, chroma, dst=self.v)
        else:
            self.y[ry0:ry1, rx0:rx1] = region
            if self.camera.detector is not None:
                h, w = self.y.shape
                small = cv2.resize(self.y, self.camera.detector, interpolation=cv2.INTER_AREA)
                cv2.resize(small, (w, h), dst=self.y, interpolation=cv2.INTER_LINEAR)
            cv2.LUT(self.y, _u8(16.0 + self.levels * gain * (219.0 / 255.0)), dst=self.y)
        sigma = self.layers.noise * noise * (219.0 / 255.0)
        self._noise(self.y, sigma)
        if self.color:
            self._noise(self.u, 0.5 * sigma)
            self._noise(self.v, 0.5 * sigma)
        return self.buf


def _chroma(i420: np.ndarray, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Views of the U and V planes of an (h·3/2)×w I420 buffer (h, w even)."""
    flat = i420.reshape(-1)
    n = (h // 2) * (w // 2)
    u = flat[h * w : h * w + n].reshape(h // 2, w // 2)
    v = flat[h * w + n : h * w + 2 * n].reshape(h // 2, w // 2)
    return u, v


def _u8(values: np.ndarray) -> np.ndarray:
    return np.clip(values + 0.5, 0, 255).astype(np.uint8)
