"""benchmarks/heldout.py's scorer on hand-made report JSONs with known answers."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "heldout.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("heldout_benchmark", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def protocol_truth() -> dict:
    """The paper's protocol per second: normal 15 BPM 0–30 s, hold 30–50 s, deep 10 BPM."""
    phase = ["normal"] * 30 + ["hold"] * 20 + ["deep"] * 20
    rate = [15.0] * 30 + [0.0] * 20 + [10.0] * 20
    return {"truth": {"expected_rr_bpm": 15.0, "phase": phase, "rate_bpm": rate}}


def steady_truth(rate: float, seconds: int = 45) -> dict:
    return {"truth": {"expected_rr_bpm": rate, "phase": ["normal"] * seconds,
                      "rate_bpm": [rate] * seconds}}  # fmt: skip


def window(start: float, accepted: bool, rr: float | None, reason: str | None = None) -> dict:
    return {"start_s": start, "end_s": start + 15.0, "accepted": accepted, "rr_bpm": rr,
            "reason": reason}  # fmt: skip


def report(rr, breathing, windows, events=(), status="ok") -> dict:
    return {"status": status, "rr_bpm": rr, "breathing": breathing, "events": list(events),
            "valid_window_fraction": 0.5, "windows": windows}  # fmt: skip


def cell(kind, modality="rgb", d=4.0, duration=70.0) -> dict:
    return dict(split="heldout", kind=kind, modality=modality, distance_m=d, pose="standing",
                breathing="", duration_s=duration, seed=1)  # fmt: skip


# Protocol windows at 0, 10, ..., 50 s: [0,15) and [10,25) normal, [20,35) mixed (1/3 hold),
# [30,45) wholly hold, [40,55) 2/3 hold, [50,65) deep.
GOOD = [window(0, True, 15.2), window(10, True, 14.6), window(20, True, 15.0),
        window(30, False, None, "breathing_absent"), window(40, False, None, "sqi"),
        window(50, True, 10.5)]  # fmt: skip
BAD = [window(0, False, None, "noise_floor"), window(10, True, 15.0), window(20, False, None),
       window(30, True, 12.0), window(40, False, None), window(50, True, 10.0)]  # fmt: skip


@pytest.fixture
def rows(bench):
    path = Path("x.mp4")
    apnea = {"type": "apnea", "start_s": 31.0, "end_s": 49.0}
    return [
        bench.make_row(cell("protocol"), path, protocol_truth(), {
            "good": report(15.1, "present", GOOD, [apnea]),
            "bad": report(11.0, "present", BAD, [{"type": "apnea", "start_s": 5.0,
                                                  "end_s": 20.0}]),
        }),
        bench.make_row(cell("steady", duration=45.0), path, steady_truth(20.0), {
            "good": report(19.0, "present", [window(0, True, 19.0), window(10, True, 19.4)]),
            "bad": report(None, "absent", [window(0, False, None, "noise_floor"),
                                           window(10, False, None, "noise_floor")]),
        }),
        bench.make_row(cell("still", duration=60.0), path, steady_truth(15.0, 60), {
            "good": report(None, "unknown", []),
            "bad": report(12.0, "present", []),
        }),
        bench.make_row(cell("empty", duration=40.0), path, {"truth": {
            "expected_rr_bpm": None, "phase": [], "rate_bpm": []}}, {
            "good": report(None, "unknown", [], status="no_person"),
            # an older release's report: no breathing verdict, no events
            "bad": {"status": "ok", "rr_bpm": 13.0, "valid_window_fraction": 0.1,
                    "windows": []},
        }),
    ]  # fmt: skip


def test_summary_scores_known_answers(bench, rows):
    good, bad = bench.scores(rows, "good"), bench.scores(rows, "bad")
    assert good["n_breathing"] == 2 and good["with_rate"] == 2 and good["within_2"] == 2
    assert good["mae"] == pytest.approx((0.1 + 1.0) / 2)
    assert good["normal"] == [True] * 5  # three protocol windows (one 1/3 in the hold), two steady
    assert good["hold_major"] == [True, True] and good["hold_whole"] == [True]
    assert good["absent"] == [] and good["still"] == [True] and good["empty"] == [True]
    assert (good["holds"], good["holds_found"], good["onset"]) == (1, 1, [1.0])
    assert good["false_events"] == 0

    assert bad["with_rate"] == 1 and bad["within_2"] == 0 and bad["mae"] == pytest.approx(4.0)
    assert bad["normal"] == [False, True, False, False, False]
    assert bad["hold_major"] == [False, True] and bad["hold_whole"] == [False]
    assert bad["absent"] == ["rgb 4 m steady"]
    assert bad["still"] == [False] and bad["empty"] == [False]
    assert (bad["holds_found"], bad["false_events"]) == (0, 1)


def test_cell_scores_and_delta(bench, rows):
    good = bench.cell_scores(rows, "good")
    bad = bench.cell_scores(rows, "bad")
    assert set(good) == {"rgb 4 m protocol", "rgb 4 m steady", "rgb 4 m still", "empty"}
    p = bad["rgb 4 m protocol"]
    assert p["err"] == pytest.approx(4.0) and p["normal"] == [False, True, False]
    assert p["hold"] == [False, True] and p["reason"] == "noise_floor"
    assert bad["rgb 4 m steady"]["breathing"] == ["absent"]
    assert bad["empty"]["breathing"] == ["–"]  # the report had no verdict
    assert good["rgb 4 m steady"]["err"] == pytest.approx(1.0)
    d = bench._delta(good["rgb 4 m protocol"], p)
    assert "err -3.90" in d and "normal +67 pp" in d and "hold +50 pp" in d
    assert bench._delta(good["rgb 4 m steady"], bad["rgb 4 m steady"]).startswith("rates 0 → 1")
    assert bench._delta(good["rgb 4 m still"], bad["rgb 4 m still"]).startswith("rates 1 → 0")
    assert bench._delta(good["empty"], good["empty"]) == "="


def test_results_file_has_both_trees_and_every_cell(bench, rows):
    meta = dict(command="c", commit="abc", src_hash="h", machine="m", videos=4, fresh=0,
                cached=8, wall_s=1.0, render_s=0.0, per_analysis_s=None)  # fmt: skip
    text = bench.summarize(rows, ["good", "bad"], meta)
    assert "## Split `heldout` (4 videos)" in text and "## Split `tune`" not in text
    assert "| breathing videos with a rate | 2 / 2 | 1 / 2 |" in text
    assert "| final RR within 2 BPM (of all breathing videos) | 100 % (2) | 0 % (0) |" in text
    assert "| breathing people reported `breathing: absent` | 0 | 1 (rgb 4 m steady) |" in text
    for key in ("rgb 4 m protocol", "rgb 4 m steady", "rgb 4 m still", "empty"):
        assert f"| {key} |" in text


def test_splits_use_disjoint_seeds_and_quick_is_small(bench):
    tune, held = bench.grid("tune"), bench.grid("heldout")
    assert len(tune) == len(held) <= 24
    assert not {c["seed"] for c in tune} & {c["seed"] for c in held}
    quick = bench.grid("tune", quick=True)
    assert len(quick) <= 12
    assert {c["kind"] for c in quick} == {c["kind"] for c in tune}
    assert {c["modality"] for c in quick} == {c["modality"] for c in tune}
