"""Privacy (issue 8): faces blurred in every image rrmon writes, no image data in reports.

The test image is sensor noise, so any blur shows as a collapse of the local spread of
pixel values; an unblurred region is byte-identical to the input.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_faults_engine import ScriptedPose, frames, person
from test_faults_input import run_main
from test_live_data import ROI, breathing_frames, write_mp4

from rrmon.config import Modality, SignalConfig, load_profile
from rrmon.engine import Engine, run
from rrmon.frames import ArrayFrame
from rrmon.outputs.figures import save_roi_png
from rrmon.outputs.files import write_outputs
from rrmon.outputs.overlay import draw_roi, face_region
from rrmon.outputs.report import build_report
from rrmon.session.analysis import Run

H, W = 360, 640


def noise() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)


def at(x: float, y: float, scale: float = 1.0):
    """A person whose face is centred near (x, y)."""
    return person(
        x0=x - 40 * scale, x1=x + 40 * scale, y_shoulder=y + 40 * scale, y_hip=y + 160 * scale
    )


def patch(img: np.ndarray, x: float, y: float, r: int = 6) -> np.ndarray:
    """The pixels just above a face's eyes (no skeleton line crosses them)."""
    x, y = int(x), int(y)
    return img[y - r : y, x - r : x + r]


def read(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def is_blurred(out: np.ndarray, src: np.ndarray, x: float, y: float) -> bool:
    return patch(out, x, y).std() < 0.3 * patch(src, x, y).std()


def test_roi_png_blurs_the_face_by_default_and_not_with_no_blur(tmp_path: Path) -> None:
    img, subject = noise(), at(320, 80)
    eyes_y = subject.keypoints[1, 1]
    roi = (280, 120, 360, 200)
    save_roi_png(tmp_path / "blur.png", draw_roi(img, roi, subject, SignalConfig()))
    raw = tmp_path / "raw.png"
    save_roi_png(raw, draw_roi(img, roi, subject, SignalConfig(), blur=False))
    assert is_blurred(read(tmp_path / "blur.png"), img, 320, eyes_y)
    assert np.array_equal(patch(read(tmp_path / "raw.png"), 320, eyes_y), patch(img, 320, eyes_y))
    # the chest itself is not blurred: the figure is for checking the ROI
    far = read(tmp_path / "blur.png")[300:340, 40:80]
    assert np.array_equal(far, img[300:340, 40:80])


def test_every_person_in_view_is_blurred_not_only_the_subject(tmp_path: Path) -> None:
    """A bystander in the detection frame is a person too (several people, issue 8)."""
    subject, bystander = at(200, 80), at(520, 60, scale=0.6)
    img = noise()
    pose = ScriptedPose([subject, bystander])
    profile = load_profile("generic", overrides={"signal": {"discard_frames": 0}})
    engine = Engine(profile, Modality.RGB, pose=pose)
    log = run([ArrayFrame(0.0, img)], engine)  # the detection frame
    assert engine.subject.record.person is subject
    report = build_report(engine, log, input_name="x", modality_reason="x")
    written = write_outputs(report, Run(engine, log), tmp_path)
    out = read(tmp_path / "roi.png")
    assert tmp_path / "roi.png" in written
    for p in (subject, bystander):
        assert is_blurred(out, img, p.keypoints[0, 0], p.keypoints[1, 1]), p.box


def test_face_region_without_face_keypoints_uses_the_box_or_shoulders() -> None:
    p = at(320, 80)
    p.keypoints[:5, 2] = 0.0  # face keypoints not seen (turned away, hood)
    (cx, cy), r = face_region(p)
    assert abs(cx - 320) < 2 and cy < p.keypoints[5, 1] and r >= 12
    p.keypoints[5:7, 2] = 0.0  # and no shoulders either: the top of the box
    (cx, cy), r = face_region(p)
    assert p.box[1] <= cy < p.box[3] and r >= 12


def test_fixed_roi_blurs_everything_outside_it(tmp_path: Path) -> None:
    img = noise()
    save_roi_png(tmp_path / "roi.png", draw_roi(img, (200, 100, 440, 260), None, SignalConfig()))
    out = read(tmp_path / "roi.png")
    assert out[10:40, 10:40].std() < 0.3 * img[10:40, 10:40].std()
    assert out[300:340, 500:600].std() < 0.3 * img[300:340, 500:600].std()
    inside = (slice(150, 160), slice(215, 225))  # between grid lines
    assert out[inside].std() > 0.8 * img[inside].std()


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_mp4(tmp_path_factory.mktemp("privacy") / "v.mp4", breathing_frames(25.0))


def _row_spread(img: np.ndarray) -> float:
    """Spread along rows in a corner outside the ROI: the sensor noise (the ramp is vertical)."""
    return float(img[2:12, 2:30, 1].astype(float).std(axis=1).mean())


def test_cli_blurs_by_default_and_no_blur_turns_it_off(video, tmp_path, monkeypatch, capsys):
    for name, extra in (("default", []), ("raw", ["--no-blur"])):
        code, _o, _e = run_main(
            monkeypatch, capsys, "analyze", str(video), "--roi", ROI, "--out",
            str(tmp_path / name), "-q", *extra,
        )  # fmt: skip
        assert code == 0
    raw_spread = _row_spread(next(breathing_frames(1.0))[1])
    assert _row_spread(read(tmp_path / "raw" / "roi.png")) == pytest.approx(raw_spread, rel=0.3)
    assert _row_spread(read(tmp_path / "default" / "roi.png")) < 0.5 * raw_spread


def _walk(value, path="report"):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(value, list):
        yield path, value
        for i, v in enumerate(value):
            yield from _walk(v, f"{path}[{i}]")
    else:
        yield path, value


def test_reports_and_csvs_hold_no_image_data(tmp_path: Path) -> None:
    engine = Engine(load_profile("generic"), Modality.RGB, pose=ScriptedPose([person()]))
    log = run(frames(30.0), engine)
    report = build_report(engine, log, input_name="v.mp4", modality_reason="test")
    write_outputs(report, Run(engine, log), tmp_path, tmp_path / "r.json")
    for name in ("report.json", "r.json"):
        text = (tmp_path / name).read_text()
        assert len(text) < 40_000  # windows and a few numbers, never pixels
        for where, value in _walk(json.loads(text)):
            if isinstance(value, list):
                assert len(value) <= max(64, len(report["windows"])), where
                assert not any(isinstance(v, list) for v in value), where  # image-shaped
            elif isinstance(value, str):
                assert len(value) < 300, where  # no base64 or data: URLs
    with open(tmp_path / "windows.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(report["windows"])
    assert all(len(v) < 40 for row in rows for v in row.values())
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "r.json", "report.json", "roi.png", "signals.png", "windows.csv",
    ]  # fmt: skip


# --- a fixed --roi on a real photograph (issue 17, item 3) ----------------------------

ZIDANE_SIZE = (640, 360)
OVERLAY_COLOURS = ((255, 255, 0), (0, 255, 0))  # grid blocks and ROI, drawn after the blur


@pytest.fixture(scope="module")
def zidane(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    """35 lossless frames of the bundled ``zidane.jpg`` (two people, two faces)."""
    from fractions import Fraction

    import av

    from rrmon.simulate.person import PHOTOS

    img = cv2.cvtColor(cv2.imread(str(PHOTOS / "zidane.jpg")), cv2.COLOR_BGR2RGB)
    img = cv2.resize(img, ZIDANE_SIZE, interpolation=cv2.INTER_AREA)
    path = tmp_path_factory.mktemp("zidane") / "zidane.mp4"
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264rgb", rate=10)
        stream.width, stream.height = ZIDANE_SIZE
        stream.pix_fmt = "rgb24"
        stream.options = {"qp": "0", "preset": "ultrafast"}
        stream.codec_context.time_base = Fraction(1, 10)
        for k in range(35):
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            frame.pts = k
            out.mux(stream.encode(frame))
        out.mux(stream.encode())
    return path, img


@pytest.fixture(scope="module")
def zidane_faces(zidane) -> list[tuple[float, float, float]]:
    """Faces (centre x, y and radius) the pose model finds on the original image."""
    from rrmon.pose.backends import load_pose

    faces = []
    for p in load_pose(load_profile("generic").pose).detect(zidane[1]):
        region = face_region(p)
        if region is not None and p.point("nose", 0.3) is not None:
            (cx, cy), r = region
            faces.append((float(cx), float(cy), float(r)))
    assert len(faces) >= 2, faces  # both men are found with their faces
    return faces


def _detail(img: np.ndarray, face: tuple[float, float, float], skip: np.ndarray) -> float:
    """Mean |Laplacian| of the gray image over a face's disc, leaving out ``skip`` pixels."""
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float64)
    lap = np.abs(cv2.Laplacian(gray, cv2.CV_64F))
    cx, cy, r = face
    yy, xx = np.mgrid[: gray.shape[0], : gray.shape[1]]
    sel = ((xx - cx) ** 2 + (yy - cy) ** 2 <= (0.9 * r) ** 2) & ~skip
    assert sel.sum() > 100
    return float(lap[sel].mean())


def _overlay(img: np.ndarray) -> np.ndarray:
    """Pixels the figure drew on (and their neighbours, which the Laplacian sees)."""
    drawn = np.zeros(img.shape[:2], bool)
    for colour in OVERLAY_COLOURS:
        drawn |= np.all(img == colour, axis=2)
    return cv2.dilate(drawn.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


@pytest.mark.slow
@pytest.mark.parametrize("roi", ["0,0,1,1", "100,0,600,360"])
def test_faces_are_blurred_with_a_fixed_roi(
    roi, zidane, zidane_faces, tmp_path, monkeypatch, capsys
):
    video, original = zidane
    out = tmp_path / "p"
    code, _o, err = run_main(
        monkeypatch, capsys, "analyze", str(video), "--roi", roi, "--out", str(out), "-q"
    )
    assert code == 0, err
    written = read(out / "roi.png")
    skip = _overlay(written)
    for face in zidane_faces:
        before, after = _detail(original, face, skip), _detail(written, face, skip)
        assert after < 0.25 * before, (roi, face, before, after)


@pytest.mark.slow
def test_without_a_pose_model_all_but_the_blocks_is_blurred(
    zidane, zidane_faces, tmp_path, monkeypatch, capsys
):
    from rrmon.outputs import files as outputs

    monkeypatch.setattr(outputs, "people_for_privacy", lambda _rgb, _cfg: None)
    video, original = zidane
    code, _o, err = run_main(
        monkeypatch, capsys, "analyze", str(video), "--roi", "0,0,1,1", "--out", str(tmp_path), "-q"
    )
    assert code == 0, err
    written = read(tmp_path / "roi.png")
    skip = _overlay(written)
    for face in zidane_faces:
        assert _detail(written, face, skip) < 0.25 * _detail(original, face, skip), face
    # the inside of a grid block is left as it was: the figure still shows what was measured
    block = np.all(written == (255, 255, 0), axis=2)
    ys, xs = np.nonzero(block)
    y, x = int(ys.min()), int(xs.min())  # the top-left block's corner
    inner = (slice(y + 3, y + 17), slice(x + 3, x + 17))
    assert np.array_equal(written[inner], original[inner])


# --- the live overlay: Foxglove's /rrmon/roi (issue 24, item 5) -----------------------


def _mcap_images(path: Path) -> list[np.ndarray]:
    """The ``/rrmon/roi`` overlays of an MCAP recording, decoded (RGB)."""
    from mcap.reader import make_reader
    from test_sinks_foxglove import _protobuf_fields

    images = []
    with path.open("rb") as fh:
        for _schema, _channel, message in make_reader(fh).iter_messages(topics=["/rrmon/roi"]):
            jpeg = _protobuf_fields(message.data)[2]  # foxglove.CompressedImage.data
            bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            images.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    return images


def _grid_lines(roi: tuple[int, int, int, int], shape: tuple[int, int]) -> np.ndarray:
    """The pixels near the ROI's outline and its blocks' outlines (drawn after the blur)."""
    from rrmon.signal.blocks import chest_grid

    drawn = np.zeros(shape, np.uint8)
    for x0, y0, x1, y1 in [roi, *chest_grid(roi, shape, SignalConfig()).boxes()]:
        cv2.rectangle(drawn, (x0, y0), (x1 - 1, y1 - 1), 1, 1)
    return cv2.dilate(drawn, np.ones((9, 9), np.uint8)).astype(bool)


@pytest.mark.slow
def test_the_live_overlay_blurs_faces_in_a_fixed_roi(zidane, zidane_faces, tmp_path):
    """``monitor --roi --mcap``: the recorded overlays showed both faces sharp (item 5)."""
    from test_faults_input import run_cli

    video, original = zidane
    detail = {}
    for name, extra in (("blurred", []), ("raw", ["--no-blur"])):
        rec = tmp_path / f"{name}.mcap"
        result = run_cli(
            "monitor", str(video), "--roi", "0,0,1,1", "--mcap", str(rec), "-q", *extra
        )
        assert result.returncode == 0, result.stderr
        images = _mcap_images(rec)
        assert images
        skip = _grid_lines((0, 0, *ZIDANE_SIZE), original.shape[:2])
        detail[name] = [
            [_detail(img, face, skip) / _detail(original, face, skip) for face in zidane_faces]
            for img in images
        ]
    assert all(r < 0.25 for ratios in detail["blurred"] for r in ratios), detail
    assert all(r > 0.5 for ratios in detail["raw"] for r in ratios), detail  # JPEG keeps detail
