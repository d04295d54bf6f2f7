"""Heart rate in ``rrmon evaluate``: references, Table 8 and the DTC points (no video)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_evaluate_tables import GROUP, _outcome

from rrmon.evaluate import study, tables
from rrmon.evaluate.manifest import load_manifest
from rrmon.evaluate.metrics import dtc_score
from rrmon.evaluate.outcome import Outcome
from rrmon.evaluate.reference import Truth, load_truth


def _hr(
    line: int,
    hr: float | None,
    hr_10s: float | None = None,
    status: str = "ok",
    truth: Truth | None = None,
    end_s: float | None = 30.0,
    platform: str = "spot",
) -> Outcome:
    """A breathing session of ``_outcome`` whose report has heart-rate fields."""
    o = _outcome(line, "rgb", platform, 2.0, "standing", 15.0, truth=truth or Truth(hr_bpm=70.0))
    o.report.update(
        hr_bpm=hr,
        hr_10s_bpm=hr if hr_10s is None else hr_10s,
        hr_status=status,
        hr_reason=None if status == "ok" else "sqi",
        hr_flags=[],
        hr_end_s=end_s,
        hr_windows=[],
    )
    return o


def _cols(table: tables.Table, group: str, level: str) -> dict[str, str]:
    row = next(r for r in table.rows if r[:2] == (group, level))
    return dict(zip(table.columns, row, strict=True))


def test_dtc_points_right_wrong_and_omitted() -> None:
    # 72 and 65 within 5 BPM of 70 (5 itself counts), 90 outside, one left out; the last
    # pair has no truth and is not scored
    s = dtc_score(
        np.array([72.0, 65.0, 90.0, np.nan, 80.0]), np.array([70.0, 70.0, 70.0, 70.0, np.nan])
    )
    assert (s.n, s.reported, s.within, s.points) == (4, 3, 2, 1)
    assert dtc_score(np.array([71.0]), np.array([70.0])).points == 1
    assert dtc_score(np.array([76.0]), np.array([70.0])).points == -1
    assert dtc_score(np.array([np.nan]), np.array([70.0])).points == 0


def test_table8_scores_right_wrong_omitted_and_counts_only_ok() -> None:
    study_ = [
        _hr(1, 72.0),  # right: +1
        _hr(2, 90.0),  # wrong: −1
        _hr(3, None, status="unknown"),  # omitted: 0
        _hr(4, 71.0, status="unknown"),  # a rate beside a status that is not ok: omitted
        _hr(5, 50.0, truth=Truth()),  # no heart-rate reference: not in the table
    ]
    t = tables.heart_rate(study_, GROUP)
    assert t.name == "table8_heart_rate"
    cols = _cols(t, "Overall", "session")
    assert (cols["Sessions"], cols["HR reported"], cols["Coverage %"]) == ("4", "2", "50.0")
    # errors 2 and 20
    assert (cols["MAE"], cols["RMSE"]) == ("11.00", f"{math.sqrt((4 + 400) / 2):.2f}")
    assert (cols["Within 5 BPM %"], cols["DTC points"]) == ("50.0", "0")
    assert _cols(t, "RGB / A", "session") == {**cols, "Group": "RGB / A"}
    # without simulated beats the 10 s truth is the session's
    assert _cols(t, "Overall", "10 s")["DTC points"] == "0"


def test_table8_scores_the_last_10_s_against_the_beats_before_hr_end_s() -> None:
    # 60 BPM for 20 s, then 90 BPM: the session's mean is neither the 10 s rate
    beats = np.concatenate([np.arange(0.0, 20.0, 1.0), 20.0 + np.arange(0.0, 25.0, 2 / 3)])
    truth = Truth(hr_bpm=75.0, hr_source="sidecar", hr_beats=beats)
    o = _hr(1, 74.0, hr_10s=88.0, truth=truth, end_s=40.0)
    assert o.reference_hr_10s_bpm == pytest.approx(90.0)
    assert truth.hr_over(5.0, 15.0) == pytest.approx(60.0)
    # 76 is right for the session (75) and wrong for the last 10 s (90)
    t = tables.heart_rate([o, _hr(2, 76.0, truth=truth, end_s=40.0)], GROUP)
    assert _cols(t, "Overall", "session")["DTC points"] == "2"
    recent = _cols(t, "Overall", "10 s")
    assert (recent["DTC points"], recent["MAE"], recent["Within 5 BPM %"]) == ("0", "8.00", "50.0")


def test_table8_only_where_a_heart_rate_reference_exists() -> None:
    without = [_outcome(1, "rgb", "spot", 2.0, "standing", 15.0, truth=Truth(rr_bpm=15.0))]
    assert "table8_heart_rate" not in {t.name for t in tables.all_tables(without, GROUP)}
    made = tables.all_tables([*without, _hr(2, 72.0)], GROUP)
    assert made[-1].name == "table8_heart_rate"


def test_session_row_has_the_heart_rate_and_its_reference() -> None:
    row = _hr(1, 72.0, hr_10s=73.0, truth=Truth(hr_bpm=70.0, hr_source="manifest")).row()
    assert (row["hr_bpm"], row["hr_10s_bpm"], row["hr_status"], row["hr_reason"]) == (
        72.0,
        73.0,
        "ok",
        None,
    )
    assert (row["reference_hr_bpm"], row["reference_hr_10s_bpm"]) == (70.0, 70.0)
    assert row["reference_hr_source"] == "manifest"


def test_written_study_has_table8_and_the_csv_columns(tmp_path: Path) -> None:
    files = study.write_outputs(
        tmp_path, [_hr(1, 72.0), _hr(2, None, status="unknown")], [], study.Options()
    )
    assert tmp_path / "table8_heart_rate.md" in files
    with (tmp_path / "sessions.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["hr_status"] for r in rows] == ["ok", "unknown"]
    assert [r["reference_hr_bpm"] for r in rows] == ["70.0", "70.0"]


def _session_with(tmp_path: Path, columns: dict[str, Any], sidecar: dict | None = None):
    (tmp_path / "v.mp4").write_bytes(b"x")
    if sidecar is not None:
        (tmp_path / "v.json").write_text(json.dumps({"generator": "rrmon simulate", **sidecar}))
    head = ",".join(["path", "modality", *columns])
    values = ",".join(["v.mp4", "rgb", *(str(v) for v in columns.values())])
    (tmp_path / "m.csv").write_text(f"{head}\n{values}\n")
    return load_manifest(tmp_path / "m.csv")


def test_manifest_reference_hr_column_is_read(tmp_path: Path) -> None:
    (session,), problems = _session_with(tmp_path, {"reference_hr_bpm": 68})
    assert not problems and session.reference_hr_bpm == 68.0
    truth = load_truth(session)
    assert (truth.hr_bpm, truth.hr_source, truth.hr_over(10.0, 20.0)) == (68.0, "manifest", 68.0)
    _, (bad,) = _session_with(tmp_path, {"reference_hr_bpm": 720})
    assert bad.message.startswith("reference_hr_bpm:")


def test_sidecar_pulse_is_the_heart_rate_reference(tmp_path: Path) -> None:
    pulse = {
        "mean_hr_bpm": 72.0,
        "hr_bpm": [72.0] * 20,
        "beats_s": np.arange(-0.5, 21, 60 / 72).tolist(),
    }
    (session,), _ = _session_with(tmp_path, {}, {"truth": {}, "pulse": pulse})
    truth = load_truth(session)
    assert (truth.hr_bpm, truth.hr_source) == (72.0, "sidecar")
    assert truth.hr_over(8.0, 18.0) == pytest.approx(72.0)
    # the manifest's value wins as the session's reference
    (session,), _ = _session_with(tmp_path, {"reference_hr_bpm": 70}, {"truth": {}, "pulse": pulse})
    assert load_truth(session).hr_bpm == 70.0
    (session,), _ = _session_with(tmp_path, {}, {"truth": {"expected_rr_bpm": 15}})
    assert load_truth(session).hr_bpm is None  # no pulse rendered: no heart-rate truth
