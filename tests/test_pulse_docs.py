"""Every pulse reason has its gate and every gate its source; the docs page is in the
nav (the pulse modules' Examples run in ``tests/test_docstring_examples.py``)."""

from __future__ import annotations

from pathlib import Path

from rrmon.pulse.gates import GATES
from rrmon.pulse.reasons import NOT_MEASURABLE, PulseReason

ROOT = Path(__file__).resolve().parents[1]


def test_every_reason_has_a_gate_and_every_gate_a_source() -> None:
    given = {g.reason for g in GATES}
    assert given == set(PulseReason)
    assert all(g.source and g.doc and g.reads for g in GATES)
    assert {GATES["modality"].reason, GATES["frame_rate"].reason} == NOT_MEASURABLE


def test_the_page_is_in_the_nav() -> None:
    assert (ROOT / "docs" / "heart-rate.md").is_file()
    assert " heart-rate.md" in (ROOT / "mkdocs.yml").read_text()
