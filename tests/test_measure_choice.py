"""Each window chooses its measure from its own data (issue 21, item 2), with known answers.

Frames are drawn here, so the truth is exact: a textured garment that moves with the
breath (displacement sees it; the intensity of a block changes only through the texture's
gradient, which a sideways sway drives too) and a plain garment whose breathing shows only
as shading (no texture: no displacement can be measured), in front of a still room. Both
run through the engine with a fixed ROI, exactly as ``rrmon analyze --roi`` does.
"""

from __future__ import annotations

import numpy as np
import pytest

from rrmon.config import Modality, load_profile
from rrmon.engine import Engine, run
from rrmon.frames import ArrayFrame

FS, RATE = 15.0, 15.0
ROI = (60, 40, 260, 180)


def _frames(kind: str, seconds: float = 40.0, seed: int = 0) -> list[ArrayFrame]:
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 1 / FS)
    breath = np.sin(2 * np.pi * RATE / 60 * t)
    y, x = np.mgrid[0:220, 0:320].astype(np.float64)
    wall = 90 + 30 * np.sin(0.3 * x) * np.cos(0.2 * y)  # the room behind, still
    frames = []
    for ti, b in zip(t, breath, strict=True):
        if kind == "textured":  # the garment's pattern rises by 0.6 px at each breath
            yy = y - 0.3 * b
            img = 120 + 40 * np.sin(0.21 * x + 0.17 * yy) + 30 * np.cos(0.13 * yy - 0.05 * x)
            img = img + rng.normal(0, 1.0, img.shape)
        else:  # a plain garment: no texture at all; the chest's shading brightens by 1.5
            img = wall.copy()
            img[20:200, 30:290] = 110.0 + 1.5 * b + rng.normal(0, 0.3)
        frames.append(ArrayFrame(float(ti), np.clip(img, 0, 255).astype(np.float32)))
    return frames


def _windows(kind: str):
    engine = Engine(load_profile(), Modality.NIR, fixed_roi=ROI)
    return run(_frames(kind), engine).windows


@pytest.mark.parametrize(("kind", "measure"), [("textured", "motion"), ("plain", "intensity")])
def test_the_measure_that_sees_the_breathing_gives_the_rate(kind: str, measure: str) -> None:
    windows = _windows(kind)
    assert windows and all(w.accepted for w in windows)
    assert {w.measure for w in windows} == {measure}
    assert all(abs(w.rr_bpm - RATE) < 0.6 for w in windows)
