"""Domain randomisation (rrmon.simulate.randomize): deterministic, split-disjoint, and a
no-op when unset."""

from __future__ import annotations

import hashlib
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

import rrmon.simulate.scenario as scenario_mod
from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.simulate.person import load_subject
from rrmon.simulate.randomize import (
    GARMENT_SPLIT,
    OWN,
    ROOM_SPLIT,
    SPLITS,
    SUBJECTS,
    Variation,
    draw,
    light_field,
    seeds,
    split_of,
)
from rrmon.simulate.scenario import Scenario, simulate

SMALL = dict(resolution=(192, 108), fps=5.0, duration_s=2.0, breathing="paper")


class _Capture:
    """Stands in for the H.264 writer: keeps every I420 buffer the renderer hands over."""

    frames: list[np.ndarray] = []

    def __init__(self, path: Path, width: int, height: int, fps: float, **kw: object) -> None:
        Path(path).write_bytes(b"")
        _Capture.frames = []
        _Capture.crf = kw.get("crf")

    def write(self, buf: np.ndarray) -> None:
        _Capture.frames.append(buf.copy())

    def __enter__(self) -> _Capture:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


@pytest.fixture
def render(monkeypatch, tmp_path):
    """Render a scenario's frames (I420 buffers, not encoded)."""
    monkeypatch.setattr(scenario_mod, "H264Writer", _Capture)

    def go(**fields: object) -> list[np.ndarray]:
        go.doc = simulate(Scenario(**{**SMALL, **fields}), tmp_path / "v.mp4")
        return list(_Capture.frames)

    return go


def _digest(frames: list[np.ndarray]) -> str:
    h = hashlib.sha1()
    for f in frames:
        h.update(f.tobytes())
    return h.hexdigest()


# Frames (I420 buffers before encoding) of these scenarios as f7dbf97, the simulator
# before randomisation, rendered them on x86_64 with the versions below; any platform
# with other builds may round differently, so the comparison is skipped there.
BEFORE = {"cv2": "5.1.0", "numpy": "2.4.6"}
BEFORE_DIGESTS = (
    (dict(modality=Modality.RGB, distance_m=3.0, pose="standing", seed=7),
     "967e306f0d3e19d167240970ba61ddaa8e33c70c"),
    (dict(modality=Modality.THERMAL, distance_m=4.0, pose="seated", seed=8,
          environment="indoor-dark"), "d55527869dbc1598b80d9b04403dfa164f248bbb"),
    (dict(modality=Modality.NIR, distance_m=3.0, pose="lying", seed=9,
          environment="indoor-dark"), "85b70c02c062ff03e88ca8eda2b69bd3a8368007"),
    (dict(modality=Modality.LOWLIGHT, distance_m=5.0, pose="standing", seed=10,
          environment="outdoor-dark"), "050b3e45b9f88868d6475f2d9fab352caf3e75ca"),
)  # fmt: skip


@pytest.mark.parametrize("fields,digest", BEFORE_DIGESTS, ids=lambda v: str(v)[:20])
def test_unset_randomisation_reproduces_the_frames_of_f7dbf97(render, fields, digest):
    if not (cv2.__version__.startswith(BEFORE["cv2"]) and np.__version__ == BEFORE["numpy"]):
        pytest.skip("reference digests were measured with other OpenCV/numpy builds")
    assert _digest(render(**fields)) == digest


def test_default_variation_is_no_variation(render):
    for mod in (Modality.RGB, Modality.NIR):
        fields = dict(modality=mod, distance_m=3.0, seed=4)
        assert _digest(render(**fields)) == _digest(render(**fields, variation=Variation()))


def test_randomised_render_is_deterministic_per_seed(render):
    person, var = draw(123)
    assert (person, var) == draw(123)
    fields = dict(modality=Modality.RGB, distance_m=3.0, seed=123, person=person, variation=var)
    first = render(**fields)
    assert _digest(first) == _digest(render(**fields))
    other_person, other = draw(124)
    assert (other_person, other) != (person, var)


def test_splits_are_disjoint_in_subjects_rooms_and_garments():
    for pools in (SUBJECTS, ROOM_SPLIT, GARMENT_SPLIT):
        assert set(pools["tune"]) and set(pools["heldout"])
        assert not set(pools["tune"]) & set(pools["heldout"])
    drawn = {s: {"person": set(), "garment": set(), "room": set()} for s in SPLITS}
    for seed in range(600):
        person, var = draw(seed)
        d = drawn[split_of(seed)]
        d["person"].add(person)
        d["room"].add(var.room)
        if var.garment != OWN:  # "own" is the subject's garment: split with the subject
            d["garment"].add(var.garment)
    for key in ("person", "garment", "room"):
        assert not drawn["tune"][key] & drawn["heldout"][key], key
        assert drawn["tune"][key] and drawn["heldout"][key]
    assert drawn["tune"]["person"] == set(SUBJECTS["tune"])  # every photograph is used
    share = np.mean([split_of(s) == "tune" for s in range(2000)])
    assert 0.45 < share < 0.55
    tune, held = seeds("tune", 50, 100), seeds("heldout", 50, 100)
    assert not set(tune) & set(held) and all(split_of(s) == "tune" for s in tune)
    assert seeds("tune", 50, 100) == tune


def test_draws_cover_the_ranges():
    vs = [draw(s)[1] for s in range(400)]
    crf = [v.crf for v in vs]
    assert min(crf) == 10 and max(crf) == 35
    noise = [v.noise_scale for v in vs]
    assert 0.5 <= min(noise) < 0.6 and 1.4 < max(noise) <= 1.5
    assert 0.3 < np.mean([v.defocus_px > 0 for v in vs]) < 0.7
    assert {v.lighting for v in vs} == {"even", "vignette", "side", "field"}


def _luma(frame: np.ndarray, h: int = 108) -> np.ndarray:
    return frame[:h].astype(np.float32)


def test_each_knob_changes_the_picture_as_it_says(render):
    still = "steady:15+hold:0.2-2"
    base = dict(modality=Modality.RGB, distance_m=2.0, seed=5, breathing=still, sway=0.0)
    plain = render(**base)
    # noise: temporal σ of a still person and room scales with noise_scale
    loud = render(**base, variation=Variation(noise_scale=1.5))
    quiet = render(**base, variation=Variation(noise_scale=0.5))

    def temporal(frames):
        return float(np.std(np.stack([_luma(f) for f in frames]), axis=0).mean())

    assert temporal(quiet) < temporal(plain) < temporal(loud)
    # defocus: less fine detail (seen without the noise; σ scales with the width: 1.5 px)
    sharp = render(**base, variation=Variation(noise_scale=0.01))
    blur = render(**base, variation=Variation(noise_scale=0.01, defocus_px=5.0))

    def detail(frames):
        return float(np.abs(cv2.Laplacian(_luma(frames[0]), -1)).mean())

    assert detail(blur) < 0.6 * detail(sharp)
    # a side light: one half of the picture darker than the other, unlike the even room
    side = render(**base, variation=Variation(lighting="side", light_strength=0.6))
    halves = [np.mean(_luma(side[0])[:, :96]), np.mean(_luma(side[0])[:, 96:])]
    even = [np.mean(_luma(plain[0])[:, :96]), np.mean(_luma(plain[0])[:, 96:])]
    assert abs(halves[0] - halves[1]) > abs(even[0] - even[1]) + 10
    # a room: another wall; a black garment: a darker body
    room = render(**base, variation=Variation(room="red-brick"))
    assert np.abs(_luma(room[0])[:20] - _luma(plain[0])[:20]).mean() > 10
    dark = render(**base, variation=Variation(garment="black-plain"))
    x0, y0, x1, y1 = render.doc["geometry"]["chest_box"]

    def chest_to_wall(frame):  # the auto-exposure sets the mean, so compare the two
        return _luma(frame)[y0:y1, x0:x1].mean() / _luma(frame)[:15].mean()

    assert chest_to_wall(dark[0]) < 0.6 * chest_to_wall(plain[0])


def test_crf_reaches_the_encoder(tmp_path):
    sizes = {}
    for crf in (10, 35):
        out = tmp_path / f"c{crf}.mp4"
        simulate(Scenario(**SMALL, seed=2, variation=Variation(crf=crf)), out)
        with av.open(str(out)) as c:
            assert c.streams.video[0].frames in (0, 10)
        sizes[crf] = out.stat().st_size
    assert sizes[10] > 3 * sizes[35]


def test_light_field_bounds():
    for kind in ("vignette", "side", "field"):
        f = light_field(kind, 0.4, 64, 36, 3)
        assert f.shape == (36, 64)
        assert f.max() == pytest.approx(1.0) and f.min() == pytest.approx(0.6, abs=1e-5)
    assert np.all(light_field("even", 0.4, 8, 6, 3) == 1.0)


def test_other_people_of_the_bundled_photographs_load():
    a, b = load_subject("bus.jpg"), load_subject("bus.jpg#2")
    assert (a.source, b.source) == ("bus.jpg", "bus.jpg#2")
    assert a.rgb.shape != b.rgb.shape and b.has_legs
    assert load_subject("zidane.jpg#0").source == "zidane.jpg#0"


def test_bad_variation_is_a_usage_error():
    bad_ones = (
        Variation(garment="tuxedo"),
        Variation(room="attic"),
        Variation(crf=60),
        Variation(noise_scale=0.0),
        Variation(lighting="disco", light_strength=0.2),
    )
    for bad in bad_ones:
        with pytest.raises(UsageError):
            Scenario(variation=bad).validated()
