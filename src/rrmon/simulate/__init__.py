"""Scenario simulator: videos of a breathing person with known ground truth.

``rrmon simulate`` (``rrmon.commands.simulate``) and the Python API below render a
real photograph of a person into a robot camera's view (the cameras of the paper's
platform table), breathing by a known waveform (the paper's normal / hold / deep
protocol, a steady rate, or a recorded waveform), under one of the paper's four
light conditions, and write the truth next to the video. See ``scenario`` for the
sidecar, ``scene`` for geometry, ``sensors`` for the modalities.
"""

from rrmon.simulate.cameras import CAMERAS, DEFAULT_CAMERA, Camera
from rrmon.simulate.scenario import Scenario, make_test_video, simulate, simulate_multi
from rrmon.simulate.sensors import ENVIRONMENTS

__all__ = [
    "CAMERAS",
    "DEFAULT_CAMERA",
    "ENVIRONMENTS",
    "Camera",
    "Scenario",
    "make_test_video",
    "simulate",
    "simulate_multi",
]
