"""``--config paper``: the paper's own method, for reproducing its tables (issue 31,
item 3). The same window judged by rrmon's gates and by the paper's alone."""

from __future__ import annotations

import numpy as np
import pytest
from test_slower_motion import FS, sway, window

from rrmon.breathing.window import WindowMethod
from rrmon.config import Modality, load_profile
from rrmon.signal.reasons import Reason

RRMON_ONLY = {"noise_floor", "below_band", "slower_motion", "displacement_noise"}


def test_the_paper_overlay_switches_off_what_rrmon_adds() -> None:
    p = load_profile("spot", "paper")
    assert p.sqi.gates == "paper" and p.sqi.spectrum == "top1" and p.sqi.min_coverage == 0
    assert not p.breathing.gate and not p.ego.enabled and not p.pulse.enabled
    assert p.signal.layout == "paper" and p.pose.passes == ("upright",)
    assert p.thresholds == load_profile("spot").thresholds  # Table III stays the platform's


def test_sway_the_paper_gates_take_for_a_rate_rrmon_rejects() -> None:
    """A breath-hold's sway: the SQI alone takes the filter's edge for a rate (rrmon's
    ``slower_motion`` says why it is none); under the paper's gates it is a rate."""
    t = np.arange(0, 25, 1 / FS)
    rrmon = WindowMethod.from_profile(load_profile(), Modality.RGB)
    paper = WindowMethod.from_profile(load_profile("generic", "paper"), Modality.RGB)
    taken = 0
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        x = sway(t.size, 64, seed) + 0.05 * rng.standard_normal((t.size, 64))
        ours, theirs = window(x, t, rrmon), window(x, t, paper)
        assert not ours.accepted
        assert not RRMON_ONLY & {g.gate for g in theirs.gates}
        if ours.reason == Reason.SLOWER_MOTION:
            taken += theirs.accepted
    assert taken >= 3


@pytest.mark.slow
def test_analyze_with_config_paper_reports_the_papers_method(steady_video, tmp_path) -> None:
    import json

    from rrmon.session.analysis import Request, analyze

    path, truth = steady_video
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}, config_file="paper"))
    report = json.loads(json.dumps(report))
    accepted = [w for w in report["windows"] if w["accepted"]]
    assert accepted and not any(
        RRMON_ONLY & {g["gate"] for g in w["gates"]} for w in report["windows"]
    )
    assert report["rr_bpm"] is not None and truth["truth"]["expected_rr_bpm"] > 0
    assert "hr_status" not in report and report["pose"]["pass"] == "upright"
