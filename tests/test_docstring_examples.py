"""The Examples sections of the public stage functions run and give what they show."""

from __future__ import annotations

import doctest
import importlib

import numpy as np
import pytest

STAGES = (
    "rrmon.window",
    "rrmon.sqi",
    "rrmon.aggregate",
    "rrmon.filtering",
    "rrmon.extract",
    "rrmon.breathing",
    "rrmon.triage",
    "rrmon.motion_map",
    "rrmon.pose.passes",
    "rrmon.casualty",
    "rrmon.board.state",
    "rrmon.sources.navsat",
    "rrmon.platform_motion",
    "rrmon.sinks.casualty",
)


@pytest.mark.parametrize("name", STAGES)
def test_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    # numpy's default printing: importing ultralytics elsewhere in the run changes it
    with np.printoptions(formatter=None, linewidth=75, precision=8):
        result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no Examples"
    assert result.failed == 0
