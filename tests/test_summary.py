"""The terminal summaries explain every reason code they print, from the table of gates
(issue 33, item 21: ``slower_motion``, ``peak_prominence`` printed, never explained)."""

from __future__ import annotations

import pytest

from rrmon.breathing.gates import GATES
from rrmon.commands.demo import print_demo
from rrmon.commands.summary import print_summary, reason_notes
from rrmon.signal.reasons import Reason


@pytest.mark.parametrize("code", [r.value for r in Reason])
def test_every_reason_code_has_a_note_from_its_gate(code: str) -> None:
    (line,) = reason_notes([code])
    gate = GATES.giving(code)[0]
    assert line.startswith(f"{code}: ") and gate.doc.split(". ")[0].rstrip(".") in line


def test_a_code_given_by_several_gates_names_them() -> None:
    (line,) = reason_notes(["camera_motion"])
    others = [g.name for g in GATES.giving("camera_motion")[1:]]
    assert f"one of {len(others)} other gates ({', '.join(others)})" in line


def _window(start: float, rr: float | None, reason: str = "") -> dict:
    accepted = rr is not None
    return {"start_s": start, "end_s": start + 15, "accepted": accepted, "rr_bpm": rr,
            "sqi": 0.5, "reason": "" if accepted else reason}  # fmt: skip


def _report() -> dict:
    windows = [
        _window(2.0, 16.7),
        _window(27.0, None, "apnea_onset"),
        _window(42.0, None, "slower_motion"),
        _window(47.0, 8.9),
        _window(52.0, None, "peak_prominence"),
        _window(57.0, None, "peak_prominence"),
    ]
    return {
        "rr_bpm": 16.7, "status": "ok", "breathing": "present", "rr_60s_bpm": 9.0,
        "respiratory_distress": True, "windows": windows,
        "events": [{"type": "apnea", "start_s": 28.5, "end_s": 46.5, "depth": 1.0}],
        "phases": [{"start_s": 2.0, "end_s": 28.5, "rr_bpm": 16.7, "windows": 4},
                   {"start_s": 47.0, "end_s": 62.0, "rr_bpm": 8.9, "windows": 1}],
        "valid_window_fraction": 0.33, "modality": "rgb", "modality_reason": "single input",
    }  # fmt: skip


TRUTH = {"truth": {"rate_bpm": [16.7] * 30 + [0.0] * 20 + [9.0] * 20,
                   "phase": ["normal"] * 30 + ["hold"] * 20 + ["deep"] * 20}}  # fmt: skip


def test_the_demo_explains_each_reason_it_printed_once(capsys: pytest.CaptureFixture) -> None:
    print_demo(_report(), TRUTH)
    out = capsys.readouterr().out
    assert "rejected (slower_motion)" in out and "rejected (peak_prominence)" in out
    foot = out[out.index("reasons (`rrmon explain REASON`") :].splitlines()[1:]
    assert [line.split(":")[0].strip() for line in foot] == [
        "apnea_onset",
        "slower_motion",
        "peak_prominence",
    ]
    assert "  slower_motion: A band-pass over a spectrum" in out
    assert "  phase   2.0– 28.5 s: 16.7 BPM" in out


def test_the_summary_explains_its_failure_stage(capsys: pytest.CaptureFixture) -> None:
    print_summary({**_report(), "rr_bpm": None, "status": "no_reliable_signal",
                   "failure_stage": "sqi"})  # fmt: skip
    out = capsys.readouterr().out
    assert "failure stage: sqi" in out
    assert "  sqi: The paper's signal quality index" in out


def test_nothing_to_explain_prints_no_footnote(capsys: pytest.CaptureFixture) -> None:
    print_summary({**_report(), "failure_stage": None})
    assert "reasons (" not in capsys.readouterr().out


def test_an_uncertain_rate_is_shown_with_its_interval(capsys: pytest.CaptureFixture) -> None:
    print_summary({**_report(), "status": "uncertain", "rr_ci_bpm": 4.61})
    out = capsys.readouterr().out
    assert "RR: 16.7 ± 4.6 BPM   status: uncertain" in out


def test_a_changed_rate_prints_each_phase_with_its_interval(capsys: pytest.CaptureFixture) -> None:
    phases = [
        {"start_s": 2.0, "end_s": 28.5, "rr_bpm": 16.7, "rr_ci_bpm": 0.62, "status": "ok",
         "windows": 4},
        {"start_s": 47.0, "end_s": 62.0, "rr_bpm": 8.9, "rr_ci_bpm": 0.9,
         "status": "uncertain", "windows": 1},
    ]  # fmt: skip
    print_summary({**_report(), "status": "uncertain", "rr_ci_bpm": 4.61, "phases": phases})
    out = capsys.readouterr().out
    assert "  phase   2.0– 28.5 s: 16.7 ± 0.6 BPM (ok)" in out
    assert "  phase  47.0– 62.0 s: 8.9 ± 0.9 BPM (uncertain)" in out


def test_one_phase_is_the_session_and_is_not_printed_again(capsys: pytest.CaptureFixture) -> None:
    one = [{"start_s": 2.0, "end_s": 62.0, "rr_bpm": 16.7, "rr_ci_bpm": 0.5, "status": "ok"}]
    print_summary({**_report(), "phases": one})
    assert "phase " not in capsys.readouterr().out
