"""The subject: a real photograph of a person, cut out with a soft matte.

The bundled photographs (``rrmon/simulate/photos``: ultralytics' two sample images,
copied) carry fixed person boxes and COCO-17 keypoints measured once with the bundled
YOLO11n-pose model, so the default scenario needs no model. For ``--person IMAGE`` the
pose model (``rrmon.pose.backends.load_pose``, the CPU default) finds the most
confident person. The person is separated from the photo's background by GrabCut
seeded with the box (probable foreground) and the skeleton (sure foreground).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rrmon.errors import InputError

# COCO-17 keypoint indices used here
L_SHOULDER, R_SHOULDER, L_HIP, R_HIP = 5, 6, 11, 12
L_KNEE, R_KNEE, L_ANKLE, R_ANKLE = 13, 14, 15, 16
_SKELETON = (
    (0, 5),
    (0, 6),
    (5, 6),
    (5, 7),
    (7, 9),
    (6, 8),
    (8, 10),
    (5, 11),
    (6, 12),
    (11, 12),
    (11, 13),
    (13, 15),
    (12, 14),
    (14, 16),
)
TORSO_SHARE = 0.30  # shoulder→hip height / stature (adult anthropometry)

# (box x0, y0, x1, y1; 17 × (x, y, confidence)) from yolo11n-pose on the bundled photos
_BUNDLED: dict[str, tuple[tuple[int, int, int, int], tuple[tuple[int, int, float], ...]]] = {
    "bus.jpg": (
        (48, 400, 244, 906),
        (
            (142, 442, 0.99),
            (148, 431, 0.93),
            (131, 433, 0.99),
            (152, 438, 0.43),
            (107, 441, 0.93),
            (157, 493, 0.99),
            (94, 499, 1.0),
            (176, 551, 0.92),
            (111, 568, 0.99),
            (174, 532, 0.9),
            (162, 534, 0.97),
            (149, 645, 1.0),
            (100, 649, 1.0),
            (179, 749, 0.99),
            (95, 757, 1.0),
            (186, 850, 0.98),
            (74, 858, 0.99),
        ),
    ),
    "zidane.jpg": (
        (744, 37, 1142, 710),
        (
            (1000, 202, 1.0),
            (1026, 173, 0.98),
            (964, 169, 0.99),
            (1052, 186, 0.52),
            (905, 178, 0.94),
            (1048, 337, 0.95),
            (854, 327, 0.99),
            (1065, 520, 0.56),
            (784, 523, 0.91),
            (1091, 485, 0.55),
            (961, 460, 0.87),
            (1034, 720, 0.48),
            (900, 720, 0.65),
            (1075, 720, 0.02),
            (920, 720, 0.04),
            (1072, 720, 0.0),
            (895, 720, 0.0),
        ),
    ),
    # the other people of the two photographs ("NAME#k": detection k, by confidence)
    "bus.jpg#2": (
        (222, 405, 343, 859),
        (
            (293, 451, 0.99),
            (298, 442, 0.93),
            (283, 443, 0.98),
            (304, 446, 0.55),
            (265, 449, 0.91),
            (318, 495, 1.0),
            (251, 499, 1.0),
            (329, 554, 0.95),
            (251, 575, 0.98),
            (279, 535, 0.91),
            (252, 616, 0.95),
            (303, 630, 1.0),
            (259, 630, 1.0),
            (301, 724, 1.0),
            (261, 718, 1.0),
            (288, 806, 0.98),
            (261, 805, 0.98),
        ),
    ),
    "zidane.jpg#0": (
        (139, 204, 1041, 714),
        (
            (652, 358, 0.98),
            (659, 332, 0.47),
            (627, 327, 0.99),
            (618, 333, 0.01),
            (529, 318, 1.0),
            (631, 427, 1.0),
            (350, 420, 0.96),
            (825, 508, 0.96),
            (211, 594, 0.56),
            (968, 544, 0.87),
            (307, 714, 0.5),
            (499, 711, 0.35),
            (319, 718, 0.12),
            (509, 598, 0.01),
            (265, 612, 0.0),
            (513, 712, 0.0),
            (297, 720, 0.0),
        ),
    ),
}
DEFAULT_PERSON = "bus.jpg"


@dataclass(frozen=True, slots=True)
class Subject:
    """A matted person cut from a photograph.

    Attributes
    ----------
    rgb:
        h×w×3 uint8 RGB crop around the person.
    alpha:
        h×w float32 matte in [0, 1].
    keypoints:
        17×2 float32 COCO keypoints (x, y) in crop pixels.
    confidence:
        17 keypoint confidences.
    source:
        Where the photo came from (file name).
    """

    rgb: np.ndarray
    alpha: np.ndarray
    keypoints: np.ndarray
    confidence: np.ndarray
    source: str

    def seen(self, index: int, min_conf: float = 0.3) -> bool:
        """Whether keypoint ``index`` was found with at least ``min_conf``."""
        return bool(self.confidence[index] >= min_conf)

    @property
    def has_legs(self) -> bool:
        """Whether knees and ankles are in the photo (a full-length person)."""
        return all(self.seen(i) for i in (L_KNEE, R_KNEE, L_ANKLE, R_ANKLE))

    @property
    def shoulder_mid(self) -> np.ndarray:
        return self.keypoints[[L_SHOULDER, R_SHOULDER]].mean(axis=0)

    @property
    def hip_mid(self) -> np.ndarray:
        return self.keypoints[[L_HIP, R_HIP]].mean(axis=0)

    @property
    def metres_per_px(self) -> float:
        """Photo scale from the shoulder→hip length of a 1.7 m adult (30 % of stature)."""
        torso_px = float(np.linalg.norm(self.hip_mid - self.shoulder_mid))
        return TORSO_SHARE * STATURE_M / torso_px


STATURE_M = 1.7


PHOTOS = Path(__file__).with_name("photos")


def _asset(name: str) -> Path:
    """Path of a bundled photograph (``bus.jpg``, ``zidane.jpg``; ``#k`` ignored)."""
    return PHOTOS / name.partition("#")[0]


def _detect(image: np.ndarray, path: Path) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """Box and 17×3 keypoints of the most confident person, from the default pose model."""
    from rrmon.config import PoseConfig
    from rrmon.pose.backends import load_pose

    people = load_pose(PoseConfig()).detect(np.ascontiguousarray(image))
    if not people:
        raise InputError(f"{path}: no person found in the photograph")
    best = max(people, key=lambda p: p.score)
    box = tuple(int(v) for v in best.box)
    return box, best.keypoints.astype(np.float32)  # type: ignore[return-value]


def _matte(rgb: np.ndarray, box: tuple[int, int, int, int], kp: np.ndarray) -> np.ndarray:
    """Soft person matte of ``rgb`` by GrabCut seeded with the box and the skeleton."""
    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = box
    size = max(x1 - x0, y1 - y0)
    sure = np.zeros((h, w), np.uint8)
    for a, b in _SKELETON:
        if kp[a, 2] >= 0.3 and kp[b, 2] >= 0.3:
            pa = tuple(int(v) for v in kp[a, :2])
            pb = tuple(int(v) for v in kp[b, :2])
            cv2.line(sure, pa, pb, 1, max(2, round(0.03 * size)))
    torso = [i for i in (L_SHOULDER, R_SHOULDER, R_HIP, L_HIP) if kp[i, 2] >= 0.3]
    if len(torso) >= 3:
        cv2.fillConvexPoly(sure, kp[torso, :2].astype(np.int32), 1)
    if kp[0, 2] >= 0.3:  # the head: a disc around the nose, twice the eye-ear span
        span = max(3.0, float(np.ptp(kp[1:5, 0])))
        cv2.circle(sure, tuple(int(v) for v in kp[0, :2]), round(0.9 * span), 1, -1)
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (round(0.12 * size) | 1,) * 2)
    near = cv2.dilate(sure, reach)
    mask = np.full((h, w), cv2.GC_BGD, np.uint8)
    mask[y0:y1, x0:x1] = cv2.GC_PR_BGD
    mask[(near > 0) & (mask == cv2.GC_PR_BGD)] = cv2.GC_PR_FGD
    mask[sure > 0] = cv2.GC_FGD
    if all(kp[i, 2] >= 0.3 for i in (L_HIP, R_HIP, L_ANKLE, R_ANKLE)):
        # between the legs is background: the triangle crotch–ankles, pulled in from the legs
        hip = kp[[L_HIP, R_HIP], :2].mean(axis=0)
        ankles = kp[[L_ANKLE, R_ANKLE], :2]
        crotch = hip + 0.3 * (ankles.mean(axis=0) - hip)
        tri = np.array([crotch, *ankles])
        tri = tri + 0.25 * (tri.mean(axis=0) - tri)
        cv2.fillConvexPoly(mask, tri.astype(np.int32), cv2.GC_BGD)
    cv2.setRNGSeed(0)  # GrabCut's GMM initialisation draws from OpenCV's global RNG
    bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.grabCut(rgb[..., ::-1].copy(), mask, None, bgd, fgd, 4, cv2.GC_INIT_WITH_MASK)
    hard = np.isin(mask, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    hard = cv2.morphologyEx(hard, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(hard)
    if count > 1:  # keep the blob that holds the torso
        cx, cy = kp[[L_SHOULDER, R_SHOULDER, L_HIP, R_HIP], :2].mean(axis=0).astype(int)
        keep = labels[min(cy, h - 1), min(cx, w - 1)]
        if keep == 0:
            keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        hard = (labels == keep).astype(np.uint8)
    return cv2.GaussianBlur(hard.astype(np.float32), (0, 0), 1.2)


def load_subject(person: str | Path | None = None) -> Subject:
    """Load and matte the person of a photograph (default: the bundled ``bus.jpg``).

    Parameters
    ----------
    person:
        ``None``, a bundled asset name (``bus.jpg``, ``zidane.jpg``, or another person
        of them: ``bus.jpg#2``, ``zidane.jpg#0``) or an image path.
    """
    name = str(person) if person is not None else DEFAULT_PERSON
    if name in _BUNDLED and not Path(name).is_file():
        path = _asset(name)
        box, kps = _BUNDLED[name]
        kp = np.array(kps, dtype=np.float32)
    else:
        path = Path(name)
        if not path.is_file():
            raise InputError(f"{path}: person photograph not found")
        box, kp = None, None  # detected below, after reading
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"{path}: not a readable image")
    rgb = bgr[..., ::-1]
    if box is None or kp is None:
        box, kp = _detect(rgb, path)
    needed = (L_SHOULDER, R_SHOULDER, L_HIP, R_HIP)
    if np.any(kp[list(needed), 2] < 0.1):
        raise InputError(f"{path}: shoulders and hips of the person are not all visible")
    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = box
    pad = round(0.08 * max(x1 - x0, y1 - y0))
    cx0, cy0, cx1, cy1 = max(0, x0 - pad), max(0, y0 - pad), min(w, x1 + pad), min(h, y1 + pad)
    crop = np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1])
    kp_crop = kp.copy()
    kp_crop[:, 0] -= cx0
    kp_crop[:, 1] -= cy0
    alpha = _matte(crop, (x0 - cx0, y0 - cy0, x1 - cx0, y1 - cy0), kp_crop)
    source = name if name in _BUNDLED else path.name
    return Subject(crop, alpha, kp_crop[:, :2].astype(np.float32), kp_crop[:, 2].copy(), source)
