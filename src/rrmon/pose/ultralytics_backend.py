"""YOLO11-pose through ultralytics and torch (``.pt`` weights, TensorRT ``.engine``, GPUs)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rrmon.errors import PoseModelError
from rrmon.pose.types import Person
from rrmon.pose.weights import resolve_weights


class UltralyticsPose:
    """YOLO11-pose through ultralytics, on ``device`` ("cpu", "cuda", "cuda:0", …)."""

    def __init__(
        self,
        model: str | None = None,
        device: str = "cpu",
        imgsz: int = 640,
        min_conf: float = 0.25,
    ) -> None:
        os.environ.setdefault("YOLO_OFFLINE", "1")
        os.environ.setdefault("YOLO_VERBOSE", "False")
        try:
            from ultralytics import YOLO
        except ImportError:
            raise PoseModelError(
                f"the pose model '{model or 'yolo11n-pose.pt'}' on --device {device} runs in "
                "ultralytics on torch, which this install does not have: install the gpu "
                "extra (make demo GPU=1, or pip install 'rrmon[gpu]'), or give an .onnx file"
            ) from None

        weights = resolve_weights(model, device)
        if device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                raise PoseModelError(
                    f"--device {device}: torch sees no CUDA GPU here; use --device cpu"
                )
        try:
            self._model = YOLO(weights, task="pose")
        except Exception as exc:  # ultralytics raises many types for a bad file or name
            raise PoseModelError(f"cannot load pose model '{weights}': {exc}") from None
        self.name = Path(weights).name
        self._device = device
        self._imgsz = imgsz
        self._conf = min_conf
        self._warm = False

    def warm_up(self) -> None:
        """One inference on a blank image, so the first real one costs what later ones do.

        The first ``predict`` pays one-off costs: ultralytics imports torchvision (and
        with it torch._dynamo, seconds on a small CPU), builds its predictor and fuses
        the model. Later results are unaffected.
        """
        if not self._warm:
            try:
                self.detect(np.zeros((self._imgsz, self._imgsz, 3), dtype=np.uint8))
            except (TypeError, ValueError, RuntimeError) as exc:  # ultralytics checks lazily
                first = (str(exc).strip() or type(exc).__name__).splitlines()[0]
                raise PoseModelError(
                    f"cannot run the pose model '{self.name}' on --device {self._device}: {first}"
                ) from None
            self._warm = True

    def detect(self, rgb: np.ndarray) -> list[Person]:
        bgr = np.ascontiguousarray(rgb[..., ::-1])
        result = self._model.predict(
            bgr, device=self._device, imgsz=self._imgsz, conf=self._conf, verbose=False
        )[0]
        if result.keypoints is None or result.boxes is None or len(result.boxes) == 0:
            return []
        boxes = result.boxes.xyxy.cpu().numpy()
        scores = result.boxes.conf.cpu().numpy()
        xy = result.keypoints.xy.cpu().numpy()
        kc = result.keypoints.conf
        conf = kc.cpu().numpy() if kc is not None else np.ones(xy.shape[:2])
        return [
            Person(
                box=tuple(float(v) for v in boxes[i]),
                score=float(scores[i]),
                keypoints=np.concatenate([xy[i], conf[i][:, None]], axis=1),
            )
            for i in range(len(boxes))
        ]
