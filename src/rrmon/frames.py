"""Frames: what every source yields and the engine consumes (paper §III-A, acquisition).

A frame is a timestamp in seconds from the source's own clock (container PTS, ROS
``header.stamp``) and an image. Two implementations share one small interface:

* ``ArrayFrame`` wraps an H×W×3 RGB or H×W gray array (cameras, ROS messages, tests);
* ``YuvFrame`` keeps a decoder's Y, U, V planes and converts only the pixels asked for,
  so the per-frame cost of a 1080p video is a crop, not a full colour conversion.

``block_means(channel, rows, cols)`` is the only per-frame accessor the signal stage
uses: it reads the pixels of the 64 blocks only, in the green channel for RGB or as mean
intensity for thermal, low-light and NIR (paper §III-C).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, Protocol

import numpy as np

Channel = Literal["green", "gray"]
Box = tuple[int, int, int, int]  # x0, y0, x1, y1 in pixels, exclusive upper bounds


class Frame(Protocol):
    """A timestamped image; see the module docstring."""

    t: float

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        ...

    def block_means(self, channel: Channel, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Mean of each block: ``rows`` (n, b, 1) and ``cols`` (n, 1, b) pixel indices → (n,)."""
        ...

    def luma_patches(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Brightness of the pixels ``rows`` (n, a, 1) × ``cols`` (n, 1, b) as float32 (n, a, b).

        For motion signals (``rrmon.signal.blocks.block_flow``): any monotone brightness scale
        serves, since a displacement estimate does not depend on the gain.
        """
        ...

    def rgb(self) -> np.ndarray:
        """The whole image as H×W×3 uint8 RGB (pose detection, figures)."""
        ...

    def brightness(self) -> float:
        """Mean gray level of the whole image on a 0–255 scale (paper §III-A, B)."""
        ...

    def crop(self, box: Box, gray: bool = False) -> np.ndarray:
        """The pixels of ``box`` (clipped to the frame) as h×w×3 uint8 RGB, or with
        ``gray`` as h×w uint8 luma: what the pulse stage reads of a face, without
        converting the whole frame (``rrmon.pulse.skin.measure_skin_crop``)."""
        ...


def _to_uint8(image: np.ndarray) -> np.ndarray:
    """Scale any numeric image to uint8 for display and pose; non-finite values become 0."""
    if image.dtype == np.uint8:
        return image
    img = np.nan_to_num(image.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if image.dtype == np.uint16:
        img = img / 257.0
    elif img.size and img.max() <= 1.0 and img.min() >= 0.0:
        img = img * 255.0
    return np.clip(img, 0, 255).astype(np.uint8)


@dataclass(frozen=True, slots=True)
class ArrayFrame:
    """A frame backed by an RGB (H×W×3) or gray (H×W) numpy array of any numeric type."""

    t: float
    image: np.ndarray

    def __post_init__(self) -> None:
        if self.image.ndim not in (2, 3) or (self.image.ndim == 3 and self.image.shape[2] != 3):
            raise ValueError(f"frame image must be H×W or H×W×3, got {self.image.shape}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[0], self.image.shape[1]

    def _scale(self) -> float:
        return 1.0 / 257.0 if self.image.dtype == np.uint16 else 1.0

    def block_means(self, channel: Channel, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        img = self.image
        if img.ndim == 3:
            px = img[rows, cols, 1] if channel == "green" else img[rows, cols].mean(axis=-1)
        else:
            px = img[rows, cols]
        px = px.astype(np.float64, copy=False)
        if img.dtype.kind == "f":
            # a camera driver's NaN/inf pixels are left out; a block with none finite is
            # NaN, and the engine drops that frame (a 0 would inject a step)
            ok = np.isfinite(px)
            if not ok.all():
                n = ok.sum(axis=(1, 2))
                with np.errstate(invalid="ignore"):
                    return np.where(ok, px, 0.0).sum(axis=(1, 2)) / n * self._scale()
        return px.mean(axis=(1, 2)) * self._scale()

    def luma_patches(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        px = self.image[rows, cols]
        if px.ndim == 4:
            px = px.mean(axis=-1, dtype=np.float32)
        px = px.astype(np.float32, copy=False)
        return np.where(np.isfinite(px), px, np.nan)  # non-finite pixels stay marked

    def rgb(self) -> np.ndarray:
        img = _to_uint8(self.image)
        return img if img.ndim == 3 else np.repeat(img[..., None], 3, axis=2)

    def brightness(self) -> float:
        img = _to_uint8(self.image)
        return float(img.mean())

    def crop(self, box: Box, gray: bool = False) -> np.ndarray:
        x0, y0, x1, y1 = clip_box(box, self.shape)
        img = _to_uint8(self.image[y0:y1, x0:x1])
        if img.ndim == 2:
            return img if gray else np.repeat(img[..., None], 3, axis=2)
        if not gray:
            return img
        luma = img.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
        return np.clip(np.rint(luma), 0, 255).astype(np.uint8)


def _plane_means(
    plane: np.ndarray, rows: np.ndarray, cols: np.ndarray, chroma: bool = False
) -> np.ndarray:
    """Block means of a uint8 plane view: one flat ``take`` through its row stride.

    ``np.take`` on flat indices is several times faster than 2-D fancy indexing, and the
    strided flat view reads the decoder's buffer in place, without copying the frame.
    With ``chroma`` the blocks are read at half resolution (``rows // 2``, ``cols // 2``).
    The indices come from ``_gather_plan``, made once per block grid and plane stride.
    """
    h, w = plane.shape
    stride = plane.strides[0]
    flat = np.lib.stride_tricks.as_strided(plane, shape=((h - 1) * stride + w,), strides=(1,))
    plan = _gather_plan(rows, cols, stride, chroma)
    px = np.take(flat, plan.index)
    if plan.weight is None:
        total = px.reshape(px.shape[0], -1).sum(axis=1, dtype=np.uint32)
    else:
        total = np.einsum("nij,nij->n", px, plan.weight, dtype=np.uint32)
    return total / plan.count


@dataclass(frozen=True, slots=True)
class _Plan:
    """Flat gather indices of one block grid in one plane layout (see ``_gather_plan``)."""

    rows: np.ndarray  # the grid's arrays, held so that their ids stay theirs
    cols: np.ndarray
    index: np.ndarray  # (n, i, j) flat indices into the plane
    weight: np.ndarray | None  # (n, i, j) uint32 multiplicity of each index, or None
    count: float  # pixels per block


_PLANS: dict[tuple[int, int, int, bool], _Plan] = {}


def _gather_plan(rows: np.ndarray, cols: np.ndarray, stride: int, chroma: bool) -> _Plan:
    """The flat indices of the blocks, cached per grid: a frame then costs one ``take``.

    A 4:2:0 chroma block reads each sample it was coded with 1, 2 or 4 times; gathering
    the distinct samples once with integer multiplicities gives the same integer sum
    as gathering all ``rows // 2, cols // 2`` (about a third of the samples). Blocks of
    consecutive rows and columns (every grid ``rrmon.signal.blocks`` lays out, and the same
    moved by the camera's motion: a new grid for every shift) get theirs from their
    first row and column alone (``_runs``).
    """
    key = (id(rows), id(cols), stride, chroma)
    plan = _PLANS.get(key)
    if plan is not None and plan.rows is rows and plan.cols is cols:
        return plan
    count = float(rows.shape[1] * cols.shape[2])
    r, c = rows[:, :, 0], cols[:, 0, :]
    wr = wc = None
    if _consecutive(r) and _consecutive(c):
        (r, wr), (c, wc) = _runs(r[:, 0], r.shape[1], chroma), _runs(c[:, 0], c.shape[1], chroma)
    elif chroma:
        (r, wr), (c, wc) = _distinct(r // 2), _distinct(c // 2)
    weight = None
    if wr is not None and wc is not None:
        if r.shape[1] * c.shape[1] < count:
            weight = (wr[:, :, None] * wc[:, None, :]).astype(np.uint32)
        else:  # no fewer distinct samples: gather all
            r, c = rows[:, :, 0] // 2, cols[:, 0, :] // 2
    index = (r[:, :, None] * stride + c[:, None, :]).astype(np.intp)
    plan = _Plan(rows, cols, index, weight, count)
    if len(_PLANS) >= 16:
        _PLANS.clear()
    _PLANS[key] = plan
    return plan


def _consecutive(idx: np.ndarray) -> bool:
    """Whether each row of ``idx`` (n, b) counts up by one."""
    return bool((np.diff(idx, axis=1) == 1).all())


def _runs(first: np.ndarray, b: int, chroma: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(n, m) indices and counts of runs of ``b`` pixels from ``first`` (n,): the pixels
    themselves (counts None), or with ``chroma`` the half-resolution samples they read,
    each with the number of its two pixels inside the run, padded with the run's last
    sample at count 0 to ``b // 2 + 1`` samples (the most a run reads).

    Examples
    --------
    >>> v, n = _runs(np.array([4, 5]), 4, chroma=True)
    >>> v.tolist(), n.tolist()  # pixels 4-7 read samples 2, 3; pixels 5-8 read 2, 3, 4
    ([[2, 3, 3], [2, 3, 4]], [[2, 2, 0], [1, 2, 1]])
    """
    if not chroma:
        return first[:, None] + np.arange(b)[None, :], None
    end = first + b - 1
    sample = first[:, None] // 2 + np.arange(b // 2 + 1)[None, :]
    inside = np.minimum(end[:, None], 2 * sample + 1) - np.maximum(first[:, None], 2 * sample)
    return np.minimum(sample, end[:, None] // 2), np.clip(inside + 1, 0, 2)


def _distinct(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, b) indices → (n, m) each row's values from its min to max, and their counts."""
    lo, hi = idx.min(axis=1), idx.max(axis=1)
    values = lo[:, None] + np.arange(int((hi - lo).max()) + 1)[None, :]
    counts = (idx[:, :, None] == values[:, None, :]).sum(axis=1)
    # values past a row's max have count 0; keep them inside the plane
    return np.minimum(values, hi[:, None]), counts


# BT.601 chroma weights of G = luma - b·(Cb-128) - c·(Cr-128), limited and full range.
_G_LIMITED = (0.391762, 0.812968)
_G_FULL = (0.344136, 0.714136)


@lru_cache(maxsize=1)
def _limited_to_full() -> tuple[np.ndarray, np.ndarray]:
    """Limited-range (16–235 luma, 16–240 chroma) → full-range tables, uint8 → uint8.

    The same float32 arithmetic as a per-pixel conversion, done once per code value.
    """
    v = np.arange(256, dtype=np.float32)
    luma = np.clip((v - 16.0) * (255.0 / 219.0), 0, 255).astype(np.uint8)
    chroma = np.clip((v - 128.0) * (255.0 / 224.0) + 128.0, 0, 255).astype(np.uint8)
    return luma, chroma


@dataclass(frozen=True, slots=True)
class YuvFrame:
    """A frame kept as planar 4:2:0 Y, U, V arrays straight from the decoder."""

    t: float
    y: np.ndarray  # H×W uint8
    u: np.ndarray  # ceil(H/2)×ceil(W/2) uint8
    v: np.ndarray
    full_range: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        return self.y.shape[0], self.y.shape[1]

    def _luma_scale(self) -> tuple[float, float]:
        return (1.0, 0.0) if self.full_range else (255.0 / 219.0, 16.0)

    def block_means(self, channel: Channel, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        gain, offset = self._luma_scale()
        luma = (_plane_means(self.y, rows, cols) - offset) * gain
        if channel == "gray":
            return luma
        # G is linear in Y, Cb, Cr, so the block mean of G follows from the planes' means;
        # chroma is subsampled 2×2 and each pixel takes the sample it was coded with
        b, c = _G_FULL if self.full_range else _G_LIMITED
        cb = _plane_means(self.u, rows, cols, chroma=True) - 128.0
        cr = _plane_means(self.v, rows, cols, chroma=True) - 128.0
        return luma - b * cb - c * cr

    def luma_patches(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Blocks of consecutive rows and columns (every grid away from the frame's edge)
        are read as whole rectangles of the plane, a third of the time of gathering each
        pixel by its row and column; a block clipped at the edge repeats pixels, and is
        gathered pixel by pixel. The same values either way."""
        r, c = rows[:, :, 0], cols[:, 0, :]
        if _consecutive(r) and _consecutive(c):
            windows = np.lib.stride_tricks.sliding_window_view(self.y, (r.shape[1], c.shape[1]))
            return windows[r[:, 0], c[:, 0]].astype(np.float32)
        return self.y[rows, cols].astype(np.float32)

    def rgb(self) -> np.ndarray:
        import cv2

        h, w = self.shape
        y, u, v = self.y, self.u, self.v
        if not self.full_range:
            # range expansion per value through tables, on the planes before upsampling
            luma, chroma = _limited_to_full()
            y, u, v = cv2.LUT(y, luma), cv2.LUT(u, chroma), cv2.LUT(v, chroma)
        u = cv2.resize(u, (w, h), interpolation=cv2.INTER_NEAREST)
        v = cv2.resize(v, (w, h), interpolation=cv2.INTER_NEAREST)
        return cv2.cvtColor(np.dstack([y, v, u]), cv2.COLOR_YCrCb2RGB)

    def brightness(self) -> float:
        gain, offset = self._luma_scale()
        return float(np.clip((self.y.mean() - offset) * gain, 0.0, 255.0))

    def crop(self, box: Box, gray: bool = False) -> np.ndarray:
        """The pixels of ``box`` converted alone, as ``rgb()`` converts them: the crop is
        widened to even bounds so that each pixel takes the chroma sample it was coded
        with, converted, and cut back (a face of a 1080p frame costs its own pixels)."""
        import cv2

        x0, y0, x1, y1 = clip_box(box, self.shape)
        if gray:
            y = np.ascontiguousarray(self.y[y0:y1, x0:x1])
            return y if self.full_range else cv2.LUT(y, _limited_to_full()[0])
        ex0, ey0 = x0 - x0 % 2, y0 - y0 % 2
        # contiguous copies first: OpenCV copies a strided view more slowly than numpy
        y = np.ascontiguousarray(self.y[ey0:y1, ex0:x1])
        u = np.ascontiguousarray(self.u[ey0 // 2 : (y1 + 1) // 2, ex0 // 2 : (x1 + 1) // 2])
        v = np.ascontiguousarray(self.v[ey0 // 2 : (y1 + 1) // 2, ex0 // 2 : (x1 + 1) // 2])
        if not self.full_range:
            luma, chroma = _limited_to_full()
            y, u, v = cv2.LUT(y, luma), cv2.LUT(u, chroma), cv2.LUT(v, chroma)
        h, w = y.shape
        size = (2 * u.shape[1], 2 * u.shape[0])  # exactly twice: each sample to its 2×2
        u = cv2.resize(u, size, interpolation=cv2.INTER_NEAREST)[:h, :w]
        v = cv2.resize(v, size, interpolation=cv2.INTER_NEAREST)[:h, :w]
        rgb = cv2.cvtColor(cv2.merge([y, np.ascontiguousarray(v), np.ascontiguousarray(u)]),
                           cv2.COLOR_YCrCb2RGB)  # fmt: skip
        return rgb[y0 - ey0 :, x0 - ex0 :]


def clip_box(box: Box, shape: tuple[int, int]) -> Box:
    """``box`` (x0, y0, x1, y1) clipped to a frame of ``shape`` (height, width).

    >>> clip_box((-5, 10, 700, 40), (480, 640))
    (0, 10, 640, 40)
    """
    h, w = shape
    x0, y0, x1, y1 = (int(v) for v in box)
    x0, y0 = min(max(0, x0), w), min(max(0, y0), h)
    return x0, y0, max(x0, min(w, x1)), max(y0, min(h, y1))


def rotated(frame: Frame, turns: int) -> Frame:
    """``frame`` turned ``turns`` quarter turns counter-clockwise (``np.rot90``'s sense).

    A container's display matrix asks for this (a phone video recorded upright); the
    planes are copied into C order, as the block-mean gathers read them by row stride.
    """
    turns %= 4
    if turns == 0:
        return frame

    def turn(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.rot90(a, turns))

    if isinstance(frame, YuvFrame):
        return YuvFrame(frame.t, turn(frame.y), turn(frame.u), turn(frame.v), frame.full_range)
    if isinstance(frame, ArrayFrame):
        return ArrayFrame(frame.t, turn(frame.image))
    raise TypeError(f"cannot rotate a {type(frame).__name__}")


def resized(frame: Frame, shape: tuple[int, int]) -> Frame:
    """``frame`` scaled to ``shape`` (height, width), kept in its own kind and type.

    A camera or stream that changes resolution mid-way keeps its field of view: scaling
    its frames back to the first size keeps every ROI and block grid where it was.
    """
    import cv2

    h, w = shape
    if isinstance(frame, YuvFrame):

        def plane(p: np.ndarray, ph: int, pw: int) -> np.ndarray:
            return cv2.resize(p, (pw, ph), interpolation=cv2.INTER_AREA)

        ch, cw = (h + 1) // 2, (w + 1) // 2
        return YuvFrame(
            frame.t, plane(frame.y, h, w), plane(frame.u, ch, cw), plane(frame.v, ch, cw),
            frame.full_range,
        )  # fmt: skip
    if isinstance(frame, ArrayFrame):
        image = frame.image
        if image.dtype not in (np.uint8, np.uint16, np.float32):
            image = image.astype(np.float32)
        return ArrayFrame(frame.t, cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA))
    raise TypeError(f"cannot resize a {type(frame).__name__}")
