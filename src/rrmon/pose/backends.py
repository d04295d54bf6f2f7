"""Loading the pose model a profile names, once per process, off the caller's thread.

``load_pose`` is the one place that decides which backend serves a configuration
(``choose_backend``):

* an ``.onnx`` file (the default on the CPU, ``rrmon.pose.weights.SHIPPED_ONNX``) →
  ``OnnxPose`` (ONNX Runtime; its CUDA provider for ``--device cuda``);
* ``.pt`` weights on the CPU → their ONNX export (``rrmon.pose.export``, made once and
  cached; needs the ``gpu`` extra) in ``OnnxPose``: the analysing process never
  imports torch;
* anything else (a TensorRT ``.engine``, ``.pt`` on ``cuda``/``mps``, other formats) →
  ``UltralyticsPose`` (ultralytics and torch).
"""

from __future__ import annotations

import atexit
import threading
from functools import lru_cache
from pathlib import Path

import numpy as np

from rrmon.config import PoseConfig
from rrmon.pose.types import Person, PoseEstimator
from rrmon.pose.weights import resolve_weights
from rrmon.workers import join, start_worker

_LOADING = threading.Lock()
EXIT_WAIT_S = 120.0  # at exit, the longest a load still running is waited for


def choose_backend(model: str | None, device: str) -> str:
    """``"onnx"`` or ``"ultralytics"`` for these weights on this device (module docstring)."""
    suffix = Path(resolve_weights(model, device)).suffix.lower()
    if suffix == ".onnx":
        return "onnx"
    if suffix == ".pt" and device == "cpu":
        return "onnx"
    return "ultralytics"


@lru_cache(maxsize=4)
def _cached(model: str | None, device: str, imgsz: int, conf: float) -> PoseEstimator:
    weights = resolve_weights(model, device)
    if choose_backend(model, device) == "ultralytics":
        from rrmon.pose.ultralytics_backend import UltralyticsPose

        return UltralyticsPose(model, device=device, imgsz=imgsz, min_conf=conf)
    from rrmon.pose.onnx_backend import OnnxPose

    path = Path(weights)
    if path.suffix.lower() != ".onnx":
        from rrmon.pose.export import ensure_onnx

        path = ensure_onnx(weights)
    return OnnxPose(path, device=device, imgsz=imgsz, min_conf=conf, name=Path(weights).name)


def load_pose(cfg: PoseConfig) -> PoseEstimator:
    """The pose estimator of a configuration, loaded once per process."""
    return _cached(cfg.model, cfg.device, cfg.imgsz, cfg.min_person_conf)


def _import_onnx_runtime() -> None:
    """Import the CPU backend and its runtime in the calling thread, before the warm-up
    thread starts: that thread then only builds and runs the model. A Ctrl-C that lands
    while two threads import at once can be swallowed by CPython's module-lock
    bookkeeping ("Exception ignored in ... _get_module_lock") and leave the other import
    waiting for good: a run interrupted at that moment hung instead of exiting 130
    (tests/test_cli_exit_codes.py, once in three full runs under load). The import costs
    the main thread a fraction of a second; the model's load and first inference, the
    slow part, still overlap with opening the input."""
    import rrmon.pose.onnx_backend as backend

    if backend.default_runtime() == "onnxruntime":
        import onnxruntime  # noqa: F401


class WarmingPose:
    """The configured pose estimator, loaded and warmed up on a background thread.

    Loading the runtime and the weights (on first use also the ONNX export; on a GPU the
    import of torch and ultralytics) and the first inference take time; started when
    ``analyze`` starts, they overlap with opening the input and decoding the discarded
    frames. ``detect`` waits for them to finish.

    A command that fails before (a still image given as a video, an unreadable file)
    exits only once the load has finished (``EXIT_WAIT_S`` at most): ended under it, ONNX
    Runtime's threads abort the process ("terminate called without an active
    exception", SIGABRT, exit 134) instead of the command's own exit code.
    """

    def __init__(self, cfg: PoseConfig) -> None:
        self.name = Path(resolve_weights(cfg.model, cfg.device)).name  # errors a user can fix
        if choose_backend(cfg.model, cfg.device) != "ultralytics":
            _import_onnx_runtime()
        self._pose: PoseEstimator | None = None
        self._error: BaseException | None = None
        self._thread = start_worker(self._load, cfg, name="rrmon-pose-warm-up")
        atexit.register(self._finish_at_exit)

    def _finish_at_exit(self) -> None:
        join(self._thread, EXIT_WAIT_S)

    def _load(self, cfg: PoseConfig) -> None:
        try:
            with _LOADING:  # one load at a time; a second waits and takes the cached one
                pose = load_pose(cfg)
                pose.warm_up()
            self._pose = pose
        except BaseException as exc:  # re-raised in the caller's thread
            self._error = exc
        finally:
            atexit.unregister(self._finish_at_exit)  # nothing left to wait for

    def ready(self) -> PoseEstimator:
        """The loaded estimator; raises what loading raised."""
        join(self._thread)
        if self._error is not None:
            raise self._error
        assert self._pose is not None
        return self._pose

    def detect(self, rgb: np.ndarray) -> list[Person]:
        return self.ready().detect(rgb)
