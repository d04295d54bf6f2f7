"""The view's own evidence that a person pose missed is still there (rrmon.pose.appearance)."""

from __future__ import annotations

import numpy as np
import pytest

from rrmon.frames import ArrayFrame
from rrmon.pose.appearance import SAME_VIEW_NCC, similarity, snapshot, unchanged

H, W = 240, 320
BOX = (120, 60, 200, 220)  # a person's box: 80 × 160 pixels


def scene(seed: int = 0, person: bool = True, noise: float = 3.0, gain: float = 1.0) -> ArrayFrame:
    """A textured wall, with a darker figure in ``BOX`` (``person``), and sensor noise."""
    rng = np.random.default_rng(1000)  # the same wall every time
    wall = 110 + 40 * rng.random((H // 8, W // 8))
    img = np.kron(wall, np.ones((8, 8)))
    if person:
        x0, y0, x1, y1 = BOX
        yy, xx = np.mgrid[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = 50 + 30 * np.sin(xx / 9.0) * np.cos(yy / 13.0)
    img = gain * img + np.random.default_rng(seed).normal(0, noise, img.shape)
    return ArrayFrame(0.0, np.clip(img, 0, 255).astype(np.uint8))


def test_the_same_view_with_fresh_noise_and_another_exposure_is_unchanged() -> None:
    seen = snapshot(scene(0), BOX)
    assert seen is not None
    assert similarity(seen, scene(1)) > 0.95
    assert unchanged(seen, scene(2, gain=1.3))  # auto exposure: zero mean, unit variance


def test_a_person_swayed_by_a_few_pixels_is_found_within_the_margin() -> None:
    seen = snapshot(scene(0), BOX)
    moved = np.roll(scene(1).image, (5, -6), axis=(0, 1))
    assert unchanged(seen, ArrayFrame(0.0, moved))


def test_the_wall_where_the_person_stood_is_a_changed_view() -> None:
    seen = snapshot(scene(0), BOX)
    score = similarity(seen, scene(1, person=False))
    assert score is not None and score < SAME_VIEW_NCC
    assert not unchanged(seen, scene(1, person=False))


@pytest.mark.parametrize("box", [(10, 10, 12, 40), (-20, -20, 2, 2)])
def test_a_box_too_small_to_compare_is_no_evidence(box) -> None:
    assert snapshot(scene(0), box) is None
    assert not unchanged(None, scene(0))


def test_a_flat_view_is_no_evidence_either_way() -> None:
    flat = ArrayFrame(0.0, np.full((H, W), 90, np.uint8))
    assert snapshot(flat, BOX) is None  # nothing to recognise later
    seen = snapshot(scene(0), BOX)
    assert similarity(seen, flat) is None  # the lights went out: not "still there"
    assert not unchanged(seen, flat)
