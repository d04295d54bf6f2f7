"""YOLO11-pose as an ONNX file, without torch (paper §III-B; the CPU path of issue 16).

The network is the one ultralytics runs, exported by ultralytics' own exporter
(``rrmon.pose.export``); what ultralytics does around it is done here in numpy and
OpenCV, step for step as ``ultralytics`` 8.4 does it for ``.pt`` weights, so that both
backends find the same people (``tests/test_pose_onnx.py`` states the tolerance):

1. ``letterbox``: scale to fit ``imgsz``, pad with gray 114 to the smallest stride-32
   rectangle, centred;
2. the network: (1, 3, H, W) RGB in 0–1 → (1, 56, N) rows of box centre and size,
   person score, and 17 × (x, y, visibility) keypoints, in letterboxed pixels;
3. ``decode``: score filter (``> min_conf``), NMS at IoU 0.7 (``cv2.dnn.NMSBoxes``), at
   most 300 people, then boxes and keypoints mapped back to the original image and
   clipped to it.

Inference runs in ONNX Runtime (CPU, or its CUDA provider when installed); OpenCV's DNN
module is the fallback when ``onnxruntime`` is missing. ``benchmarks/pose_backends.py``
compares them.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rrmon.errors import PoseModelError
from rrmon.pose.types import Person

STRIDE = 32
PAD_VALUE = 114
IOU_NMS = 0.7  # ultralytics' default ``iou``
MAX_DET = 300  # ultralytics' default ``max_det``
N_KEYPOINTS = 17
RUNTIMES = ("onnxruntime", "opencv")


@dataclass(frozen=True, slots=True)
class Letterbox:
    """How an image was letterboxed: scale per axis and the left/top padding in pixels."""

    gain_x: float
    gain_y: float
    pad_x: int
    pad_y: int


def letterbox(rgb: np.ndarray, imgsz: int, stride: int = STRIDE) -> tuple[np.ndarray, Letterbox]:
    """Resize ``rgb`` (H×W×3 uint8) to fit ``imgsz`` and pad to a multiple of ``stride``.

    As ultralytics' ``LetterBox(auto=True, center=True)``: ratio r = min(imgsz/H,
    imgsz/W), each side rounded, bilinear resize, padding split around the image
    (``round(d - 0.1)`` before, ``round(d + 0.1)`` after).
    """
    h, w = rgb.shape[:2]
    r = min(imgsz / h, imgsz / w)
    new_w, new_h = max(round(w * r), 1), max(round(h * r), 1)
    dw, dh = (imgsz - new_w) % stride / 2, (imgsz - new_h) % stride / 2
    img = (
        rgb
        if (w, h) == (new_w, new_h)
        else cv2.resize(rgb, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    )
    top, bottom = round(dh - 0.1), round(dh + 0.1)
    left, right = round(dw - 0.1), round(dw + 0.1)
    img = cv2.copyMakeBorder(
        img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3
    )
    return img, Letterbox(new_w / w, new_h / h, left, top)


def to_tensor(img: np.ndarray) -> np.ndarray:
    """H×W×3 uint8 RGB → (1, 3, H, W) float32 in 0–1, contiguous."""
    x = np.ascontiguousarray(img.transpose(2, 0, 1)[None]).astype(np.float32)
    x /= 255.0
    return x


def decode(out: np.ndarray, lb: Letterbox, shape: tuple[int, int], min_conf: float) -> list[Person]:
    """The network's (1, 56, N) output → people in the original image of ``shape`` (H, W)."""
    pred = out[0].T  # (N, 56)
    pred = pred[pred[:, 4] > min_conf]
    if not len(pred):
        return []
    cx, cy, bw, bh = pred[:, 0], pred[:, 1], pred[:, 2], pred[:, 3]
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
    scores = pred[:, 4]
    # NMSBoxes takes (x, y, w, h); with float boxes its IoU is ultralytics' (no +1)
    xywh = np.stack([boxes[:, 0], boxes[:, 1], bw, bh], axis=1).astype(np.float64)
    keep = cv2.dnn.NMSBoxes(xywh.tolist(), scores.astype(np.float64).tolist(), min_conf, IOU_NMS)
    keep = np.asarray(keep, dtype=np.intp).reshape(-1)
    keep = keep[np.argsort(-scores[keep], kind="stable")][:MAX_DET]
    h, w = shape
    boxes = boxes[keep].astype(np.float64)
    boxes[:, [0, 2]] = ((boxes[:, [0, 2]] - lb.pad_x) / lb.gain_x).clip(0, w)
    boxes[:, [1, 3]] = ((boxes[:, [1, 3]] - lb.pad_y) / lb.gain_y).clip(0, h)
    kpts = pred[keep, 5:].reshape(len(keep), N_KEYPOINTS, 3).astype(np.float64)
    kpts[..., 0] = ((kpts[..., 0] - lb.pad_x) / lb.gain_x).clip(0, w)
    kpts[..., 1] = ((kpts[..., 1] - lb.pad_y) / lb.gain_y).clip(0, h)
    return [
        Person(
            box=tuple(float(v) for v in boxes[i]), score=float(scores[keep[i]]), keypoints=kpts[i]
        )
        for i in range(len(keep))
    ]


def default_runtime() -> str:
    """ONNX Runtime when it is installed, else OpenCV's DNN module."""
    import importlib.util

    return "onnxruntime" if importlib.util.find_spec("onnxruntime") else "opencv"


class OnnxPose:
    """YOLO11-pose from an ONNX file through ONNX Runtime or OpenCV DNN (no torch).

    ``threads`` bounds the runtime's intra-op threads (default: one per core, at most
    2: the decoder threads share the cores); ``device`` "cuda"/"cuda:N" asks for ONNX
    Runtime's CUDA provider.
    """

    def __init__(
        self,
        path: str | Path,
        device: str = "cpu",
        imgsz: int = 640,
        min_conf: float = 0.25,
        runtime: str | None = None,
        threads: int | None = None,
        name: str | None = None,
    ) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise PoseModelError(f"{path}: pose model file not found")
        self.name = name or self.path.name
        self.runtime = runtime or default_runtime()
        if self.runtime not in RUNTIMES:
            raise ValueError(f"runtime {self.runtime!r}: one of {RUNTIMES}")
        if not re.fullmatch(r"cpu|cuda(:\d+)?", device):
            raise PoseModelError(
                f"--device {device}: an ONNX pose model runs on cpu or cuda[:N] (ONNX Runtime)"
            )
        self.device = device
        self._imgsz = imgsz
        self._conf = min_conf
        self._threads = threads or min(2, os.cpu_count() or 1)
        self._warm = False
        try:
            self._run = self._load_ort() if self.runtime == "onnxruntime" else self._load_cv2()
        except PoseModelError:
            raise
        except Exception as exc:  # a damaged file or a graph the runtime cannot run
            msg = str(exc).strip().splitlines()
            why = msg[-1] if msg else type(exc).__name__
            raise PoseModelError(f"cannot load pose model '{path}': {why[:300]}") from None

    def _load_ort(self) -> Callable[[np.ndarray], np.ndarray]:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = self._threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        # idle runtime threads must not spin on the cores the decoder is using
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        providers = ["CPUExecutionProvider"]
        if self.device.startswith("cuda"):
            if "CUDAExecutionProvider" not in ort.get_available_providers():
                raise PoseModelError(
                    f"--device {self.device} with an ONNX model needs onnxruntime-gpu "
                    "(no CUDA provider here), or .pt weights in ultralytics on torch (the gpu "
                    "extra: pip install 'rrmon[gpu]'); on this computer, --device cpu"
                )
            index = self.device.partition(":")[2] or "0"
            providers.insert(0, ("CUDAExecutionProvider", {"device_id": int(index)}))
        session = ort.InferenceSession(str(self.path), opts, providers=providers)
        name = session.get_inputs()[0].name

        def run(x: np.ndarray) -> np.ndarray:
            return session.run(None, {name: x})[0]

        return run

    def _load_cv2(self) -> Callable[[np.ndarray], np.ndarray]:
        if self.device != "cpu":
            raise PoseModelError(f"--device {self.device}: OpenCV's DNN runtime runs on the CPU")
        net = cv2.dnn.readNetFromONNX(str(self.path))

        def run(x: np.ndarray) -> np.ndarray:
            net.setInput(x)
            return net.forward()

        return run

    def warm_up(self) -> None:
        """One inference on a blank image (the runtime allocates on the first run)."""
        if not self._warm:
            self.detect(np.zeros((self._imgsz, self._imgsz, 3), dtype=np.uint8))
            self._warm = True

    def detect(self, rgb: np.ndarray) -> list[Person]:
        """People in an H×W×3 uint8 RGB image."""
        img, lb = letterbox(rgb, self._imgsz)
        out = np.asarray(self._run(to_tensor(img)))
        if out.ndim != 3 or out.shape[1] != 5 + 3 * N_KEYPOINTS:
            raise PoseModelError(
                f"{self.path.name}: not a YOLO pose model (output shape {tuple(out.shape)}, "
                f"expected (1, {5 + 3 * N_KEYPOINTS}, N))"
            )
        return decode(out, lb, rgb.shape[:2], self._conf)
