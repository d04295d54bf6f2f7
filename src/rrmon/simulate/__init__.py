"""Scenario simulator: videos of breathing people with known ground truth.

``rrmon simulate`` (``rrmon.commands.simulate``) and the Python API below render a
real photograph of a person into a robot camera's view (the cameras of the paper's
platform table), standing, seated or lying on the ground with a body of some volume,
breathing by a known waveform (the paper's normal / hold / deep protocol, a steady
rate, or a recorded waveform) with a heartbeat and postural sway, under one of the
paper's four light conditions, and write the truth next to the video. Scenes may hold
up to four people (``crowd``). See ``scenario`` for the sidecar, ``scene`` and
``lying`` for geometry, ``physiology`` for body motion, ``sensors`` for the
modalities.
"""

from rrmon.simulate.cameras import CAMERAS, DEFAULT_CAMERA, Camera
from rrmon.simulate.crowd import crowd_scenario
from rrmon.simulate.scenario import make_test_video, simulate, simulate_multi
from rrmon.simulate.sensors import ENVIRONMENTS
from rrmon.simulate.spec import PersonSpec, Scenario

__all__ = [
    "CAMERAS",
    "DEFAULT_CAMERA",
    "ENVIRONMENTS",
    "Camera",
    "PersonSpec",
    "Scenario",
    "crowd_scenario",
    "make_test_video",
    "simulate",
    "simulate_multi",
]
