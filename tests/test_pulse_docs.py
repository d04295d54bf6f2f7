"""The Examples of rrmon.pulse and rrmon.simulate.pulse run and give what they show; the
pulse package stands beside breathing in the layering; the docs page is in the nav."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import numpy as np
import pytest

from rrmon.pulse.gates import GATES
from rrmon.pulse.reasons import NOT_MEASURABLE, PulseReason

MODULES = (
    "rrmon.pulse.aggregate",
    "rrmon.pulse.chrominance",
    "rrmon.pulse.reasons",
    "rrmon.pulse.skin",
    "rrmon.pulse.spectrum",
    "rrmon.pulse.stream",
    "rrmon.pulse.track",
    "rrmon.pulse.window",
    "rrmon.simulate.pulse",
)
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    with np.printoptions(formatter=None, linewidth=75, precision=8):
        result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no Examples"
    assert result.failed == 0


def test_every_reason_has_a_gate_and_every_gate_a_source() -> None:
    given = {g.reason for g in GATES}
    assert given == set(PulseReason)
    assert all(g.source and g.doc and g.reads for g in GATES)
    assert {GATES["modality"].reason, GATES["frame_rate"].reason} == NOT_MEASURABLE


def test_the_page_is_in_the_nav() -> None:
    assert (ROOT / "docs" / "heart-rate.md").is_file()
    assert " heart-rate.md" in (ROOT / "mkdocs.yml").read_text()
