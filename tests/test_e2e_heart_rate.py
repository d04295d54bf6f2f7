"""Heart rate end to end (issue 32): ``rrmon simulate --heart-rate`` renders a pulse,
``rrmon analyze`` measures it from the face the pose model finds, in the report, per
person with ``--people all``, and in the summary; without the flag nothing changes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_simulate_cli import _run as _simulate

from rrmon.config import Modality
from rrmon.session.analysis import Request, analyze
from rrmon.simulate.pulse import mean_rate

pytestmark = pytest.mark.slow

# 1280x720 at 30 fps, lightly encoded (CRF 10): the pulse of a face at 2 m survives the
# encoder (docs/heart-rate.md, "Skin limit"), and 26 s hold windows far enough apart to
# corroborate each other (rrmon.pulse.aggregate.corroborated)
HR_VIDEO = ("--resolution", "1280x720", "--fps", "30", "--crf", "10", "--distance", "2")


@pytest.fixture(scope="module")
def hr_video(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("hr") / "hr72.mp4"
    mp = pytest.MonkeyPatch()
    try:
        code = _simulate(mp, str(out), *HR_VIDEO, "--duration", "26", "--seed", "7",
                         "--breathing", "steady:15", "--heart-rate", "72")  # fmt: skip
    finally:
        mp.undo()
    assert code == 0
    return out, json.loads(out.with_suffix(".json").read_text())


def test_simulate_heart_rate_sets_the_rendered_pulse(hr_video) -> None:
    _, doc = hr_video
    assert doc["scenario"]["heart_rate"] == 72.0
    assert abs(doc["pulse"]["mean_hr_bpm"] - 72.0) < 3.0  # the drawn trend is ±4 %


def test_a_pulse_at_72_at_2_m_is_measured_within_5_bpm(hr_video, capsys) -> None:
    path, doc = hr_video
    report, _ = analyze(Request(inputs={Modality.RGB: str(path)}))
    assert report["hr_status"] == "ok", report["hr_reason"]
    rated = [w for w in report["hr_windows"] if w["status"] == "ok"]
    assert rated
    for w in rated:
        assert abs(w["hr_bpm"] - mean_rate(doc["pulse"], w["start_s"], w["end_s"])) <= 5.0
    assert abs(report["hr_bpm"] - doc["pulse"]["mean_hr_bpm"]) <= 5.0
    assert report["hr_10s_bpm"] is not None


def test_a_video_without_a_pulse_gives_no_heart_rate(tmp_path, monkeypatch) -> None:
    """The demo's video (no pulse rendered) had one window of 59 pass its gates, at 56
    BPM: a lone window is not a heart rate (rrmon.pulse.aggregate.corroborated)."""
    out = tmp_path / "nopulse.mp4"
    code = _simulate(monkeypatch, str(out), *HR_VIDEO, "--duration", "26", "--seed", "7",
                     "--breathing", "steady:15")  # fmt: skip
    assert code == 0
    report, _ = analyze(Request(inputs={Modality.RGB: str(out)}))
    assert report["hr_bpm"] is None and report["hr_10s_bpm"] is None
    assert report["hr_status"] == "unknown"


def test_people_all_gives_each_person_their_heart_rate(hr_video) -> None:
    path, doc = hr_video
    report, _ = analyze(
        Request(inputs={Modality.RGB: str(path)}, overrides={"pose": {"people": "all"}})
    )
    assert report["people"]
    person = report["people"][0]
    assert {"hr_bpm", "hr_10s_bpm", "hr_status", "hr_reason", "hr_flags", "hr_windows"} <= set(
        person
    )
    assert person["hr_windows"] == report["hr_windows"]  # the primary is person 1


def test_without_the_flag_the_video_is_the_one_rendered_before(tmp_path, monkeypatch) -> None:
    from rrmon.simulate import Scenario, simulate

    small = ("--resolution", "160x96", "--fps", "10", "--duration", "2", "--seed", "3")
    assert _simulate(monkeypatch, str(tmp_path / "cli.mp4"), *small) == 0
    simulate(Scenario(resolution=(160, 96), fps=10.0, duration_s=2.0, seed=3), tmp_path / "api.mp4")
    assert (tmp_path / "cli.mp4").read_bytes() == (tmp_path / "api.mp4").read_bytes()
    doc = json.loads((tmp_path / "cli.json").read_text())
    assert "pulse" not in doc and "heart_rate" not in doc["scenario"]


def test_a_heart_rate_that_is_no_number_is_a_usage_error(tmp_path, monkeypatch, capsys) -> None:
    code = _simulate(monkeypatch, str(tmp_path / "x.mp4"), "--heart-rate", "fast")
    assert code != 0
    assert "--heart-rate" in capsys.readouterr().err
