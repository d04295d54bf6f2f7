"""The Examples sections of the public stage functions run and give what they show."""

from __future__ import annotations

import doctest
import importlib

import numpy as np
import pytest

STAGES = (
    "rrmon.breathing.window",
    "rrmon.breathing.verdict",
    "rrmon.signal.gates",
    "rrmon.signal.sqi",
    "rrmon.breathing.aggregate",
    "rrmon.signal.filtering",
    "rrmon.signal.blocks",
    "rrmon.breathing.amplitude",
    "rrmon.breathing.detectability",
    "rrmon.triage.start",
    "rrmon.motion.map",
    "rrmon.motion.camera",
    "rrmon.motion.corners",
    "rrmon.pose.passes",
    "rrmon.triage.casualty",
    "rrmon.triage.board.state",
    "rrmon.sources.navsat",
    "rrmon.motion.platform",
    "rrmon.sinks.casualty",
    "rrmon.sinks.http",
    "rrmon.sinks.foxglove",
    "rrmon.sinks.exchange",
    "rrmon.sources.platform",
    "rrmon.frames",
    "rrmon.commands.summary",
    "rrmon.commands.simulate",
    "rrmon.pulse.aggregate",
    "rrmon.pulse.chrominance",
    "rrmon.pulse.reasons",
    "rrmon.pulse.skin",
    "rrmon.pulse.spectrum",
    "rrmon.pulse.stream",
    "rrmon.pulse.track",
    "rrmon.pulse.window",
    "rrmon.simulate.pulse",
    "rrmon.evaluate.metrics",
)


@pytest.mark.parametrize("name", STAGES)
def test_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    # numpy's default printing: importing ultralytics elsewhere in the run changes it
    with np.printoptions(formatter=None, linewidth=75, precision=8):
        result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no Examples"
    assert result.failed == 0
