"""Start-up: ``rrmon --help`` and usage errors answer without the heavy stack (issue 16).

The command modules import numpy, scipy, OpenCV, PyAV, matplotlib, ultralytics and
rich's progress bars inside the command functions; this checks ``sys.modules`` of a fresh
interpreter after the command line has answered.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "cv2", "av", "matplotlib", "torch", "ultralytics", "rich.progress")
DRIVER = r"""
import json, runpy, sys
sys.argv = ["rrmon", *sys.argv[1:]]
code = 0
try:
    runpy.run_module("rrmon", run_name="__main__")
except SystemExit as exc:
    code = exc.code
print("MODULES " + json.dumps({"exit": code, "loaded": sorted(sys.modules)}))
"""


def _modules(*args: str) -> tuple[int, set[str], str]:
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER, *args], capture_output=True, text=True, timeout=120
    )
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("MODULES "))
    doc = json.loads(line[8:])
    return doc["exit"], set(doc["loaded"]), proc.stdout + proc.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("--help",),
        ("analyze", "--help"),
        ("monitor", "--help"),
        ("evaluate", "--help"),
        ("telemetry", "--help"),
        ("analyze", "--no-such-option"),
    ],
)
def test_help_and_usage_errors_do_not_import_the_heavy_stack(args):
    code, loaded, text = _modules(*args)
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
    if args[-1] == "--help":
        assert code == 0 and "Usage" in text
    else:
        assert code != 0 and "--no-such-option" in text


BLAS_THREADS = r"""
import json, os
import rrmon
import numpy as np
from numpy.linalg import svd
print(json.dumps(os.environ.get("OPENBLAS_NUM_THREADS")))
"""


@pytest.mark.parametrize(("given", "expected"), [(None, "1"), ("2", "2")])
def test_rrmon_asks_blas_for_one_thread_unless_told(given: str | None, expected: str) -> None:
    """Issue 34: small SVDs on a BLAS spread over two busy cores took 30 ms, not 0.8 ms;
    importing rrmon sets one thread before numpy loads its BLAS, and a user's own setting
    stays."""
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS",)}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    proc = subprocess.run(
        [sys.executable, "-c", BLAS_THREADS], capture_output=True, text=True, env=env, check=True
    )
    assert json.loads(proc.stdout) == expected
