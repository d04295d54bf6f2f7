"""Input that is not usable, and a truncated file that partly is (issue 8).

Each unusable input must give one line on stderr naming the file and the problem, exit
code 3 and no traceback (``--debug`` shows one). Most cases call ``rrmon.cli.main`` in
this process, which is the same code path as the installed script; a few run
``python -m rrmon`` in a subprocess to prove the whole chain.
"""

from __future__ import annotations

import struct
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest
from test_live_data import ROI, breathing_frames, write_bag

from rrmon import cli
from rrmon.commands.inputs import parse_roi
from rrmon.config import Modality
from rrmon.errors import EXIT_INPUT, EXIT_INTERNAL, InputError
from rrmon.session.analysis import Request, analyze
from rrmon.sources import open_source

DURATION_S = 40.0


def write_video(
    path: Path,
    codec: str = "libx264rgb",
    fmt: str | None = None,
    n: int | None = None,
    options: dict[str, str] | None = None,
    duration_s: float = DURATION_S,
) -> Path:
    """The breathing scene of ``test_live_data`` at 10 fps in any codec and container."""
    pix = {"libx264rgb": "rgb24", "mjpeg": "yuvj420p"}.get(codec, "yuv420p")
    with av.open(str(path), "w", format=fmt, options=options or {}) as out:
        stream = out.add_stream(codec, rate=10)
        stream.height, stream.width = 96, 128
        stream.pix_fmt = pix
        if codec.startswith("libx264"):
            stream.options = {"qp": "0", "preset": "ultrafast"}
        stream.codec_context.time_base = Fraction(1, 10)
        for k, (_t, img) in enumerate(breathing_frames(duration_s)):
            if n is not None and k >= n:
                break
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            frame.pts = k
            out.mux(stream.encode(frame))
        out.mux(stream.encode())
    return path


def cut(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


@pytest.fixture(scope="module")
def media(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("faults")
    m: dict[str, Path] = {"dir": root}
    m["mp4"] = write_video(root / "good.mp4")  # moov at the end, as most encoders write
    m["faststart"] = write_video(root / "fast.mp4", options={"movflags": "faststart"})
    m["mkv"] = write_video(root / "good.mkv")
    m["avi"] = write_video(root / "good.avi", codec="mpeg4")
    m["small_avi"] = write_video(root / "small.avi", codec="mpeg4", n=40)
    (root / "empty.mp4").write_bytes(b"")
    m["empty"] = root / "empty.mp4"
    (root / "notes.mp4").write_text("meeting notes, definitely not a video\n")
    m["text"] = root / "notes.mp4"
    m["missing"] = root / "gone.mp4"
    # an audio-only MP4
    with av.open(str(root / "audio.mp4"), "w") as out:
        stream = out.add_stream("aac", rate=16000)
        for i in range(10):
            frame = av.AudioFrame.from_ndarray(
                np.zeros((1, 1024), np.float32), format="fltp", layout="mono"
            )
            frame.sample_rate, frame.pts = 16000, i * 1024
            out.mux(stream.encode(frame))
        out.mux(stream.encode())
    m["audio"] = root / "audio.mp4"
    # an AVI whose codec FourCC no decoder knows
    avi = m["small_avi"].read_bytes()
    (root / "alien.avi").write_bytes(avi.replace(b"FMP4", b"ZQ9X"))
    m["codec"] = root / "alien.avi"
    # frame-rate metadata: 1 000 000 fps, and one frame per 11.6 days (AVI strh scale/rate)
    rate_at = avi.index(b"vidsFMP4") + 20  # fccType, fccHandler, flags, …
    assert struct.unpack("<II", avi[rate_at : rate_at + 8]) == (1, 10)
    for name, scale, rate in (("fast", 1, 1_000_000), ("slow", 1_000_000, 1)):
        p = root / f"rate_{name}.avi"
        p.write_bytes(avi[:rate_at] + struct.pack("<II", scale, rate) + avi[rate_at + 8 :])
        m[f"rate_{name}"] = p
    # an MP4 whose media time scale is zero
    mp4 = bytearray(write_video(root / "short.mp4", n=40).read_bytes())
    at = mp4.index(b"mdhd") + 16
    mp4[at : at + 4] = struct.pack(">I", 0)
    (root / "timescale0.mp4").write_bytes(bytes(mp4))
    m["rate_zero"] = root / "timescale0.mp4"
    return m


def run_main(monkeypatch: pytest.MonkeyPatch, capsys, *args: str) -> tuple[int, str, str]:
    """``rrmon ARGS`` in this process: (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["rrmon", *args])
    code = 0
    try:
        cli.main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rrmon", *args], capture_output=True, text=True, timeout=300
    )


def assert_one_line_error(err: str, path: Path, *words: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("error:") and str(path) in lines[0], lines[0]
    for word in words:
        assert word in lines[0], lines[0]


UNUSABLE = {
    "missing": "no such file",
    "empty": "empty",
    "text": "not a readable video",
    "audio": "no video stream",
    "codec": "unsupported video codec",
    "rate_fast": "frame rate",
    "rate_slow": "frame rate",
    "rate_zero": "frame rate",
}


@pytest.mark.parametrize("case", sorted(UNUSABLE))
def test_unusable_input_is_one_line_and_exit_3(case, media, monkeypatch, capsys) -> None:
    path = media[case]
    code, _out, err = run_main(monkeypatch, capsys, "analyze", str(path), "--roi", ROI, "-q")
    assert code == EXIT_INPUT
    assert_one_line_error(err, path, UNUSABLE[case])


def test_mp4_cut_before_its_index_is_unreadable(media, monkeypatch, capsys) -> None:
    path = cut(media["mp4"], media["dir"] / "cut_index.mp4", 0.6)
    code, _out, err = run_main(monkeypatch, capsys, "analyze", str(path), "--roi", ROI, "-q")
    assert code == EXIT_INPUT
    assert_one_line_error(err, path, "not a readable video")
    assert "Errno" not in err  # the reason, not FFmpeg's error number


@pytest.mark.parametrize("kind", ["faststart", "mkv", "avi"])
def test_truncated_file_gives_results_for_the_readable_frames(kind, media) -> None:
    path = cut(media[kind], media["dir"] / f"cut_{media[kind].name}", 0.7)
    report, _engine = analyze(Request({Modality.RGB: str(path)}, roi=parse_roi(ROI)))
    assert report["status"] == "ok"
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)
    assert 15.0 < report["duration_s"] < DURATION_S - 2.0
    assert any("truncated" in w and str(path) in w for w in report["warnings"]), report["warnings"]


def test_complete_files_have_no_truncation_warning(media) -> None:
    for kind in ("mp4", "faststart", "mkv", "avi"):
        src = open_source(media[kind])
        assert sum(1 for _ in src) == int(DURATION_S * 10)
        assert src.warnings == [], kind


def test_zero_byte_and_folder_and_missing_raise_input_error(media) -> None:
    for path in (media["empty"], media["dir"], media["missing"]):
        with pytest.raises(InputError, match=str(path)):
            open_source(path)


def test_bag_without_the_topic_is_one_line_and_exit_3(tmp_path, monkeypatch, capsys) -> None:
    bag = write_bag(tmp_path / "bag", {"/cam/rgb": ("bgr8", breathing_frames(1.0))})
    code, _out, err = run_main(
        monkeypatch, capsys, "analyze", str(bag), "--topic", "/cam/nir", "--roi", ROI, "-q"
    )
    assert code == EXIT_INPUT
    assert_one_line_error(err, bag, "no image topic '/cam/nir'", "/cam/rgb")


def test_bug_is_exit_4_with_one_line(media, monkeypatch, capsys) -> None:
    import rrmon.session.analysis  # the command imports ``analyze`` from here when it runs

    def broken(*_a, **_k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(rrmon.session.analysis, "analyze", broken)
    code, _out, err = run_main(monkeypatch, capsys, "analyze", str(media["mp4"]), "-q")
    assert code == EXIT_INTERNAL
    assert err.count("\n") == 1 and "internal error" in err and "--debug" in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_real_command_line_one_line_and_debug_traceback(media) -> None:
    path = media["text"]
    plain = run_cli("analyze", str(path), "--roi", ROI)
    assert plain.returncode == EXIT_INPUT
    assert_one_line_error(plain.stderr, path, "not a readable video")
    debug = run_cli("--debug", "analyze", str(path), "--roi", ROI)
    assert debug.returncode != 0
    assert "Traceback" in debug.stderr and "InputError" in debug.stderr


# --- issue 17: a corrupt stretch, still images, special files ----------------------


@pytest.fixture(scope="module")
def corrupt_middle(media) -> Path:
    """The 40 s recording with 7 % of its bytes zeroed in the middle (a bad card sector)."""
    data = bytearray(media["mp4"].read_bytes())
    a, b = int(len(data) * 0.45), int(len(data) * 0.52)
    data[a:b] = bytes(b - a)
    path = media["dir"] / "corrupt_middle.mp4"
    path.write_bytes(bytes(data))
    return path


def _decodable_per_packet(path: Path) -> int:
    """Frames PyAV decodes when each bad packet is skipped (what rrmon must get)."""
    n = 0
    with av.open(str(path)) as c:
        for packet in c.demux(c.streams.video[0]):
            try:
                n += len(packet.decode())
            except av.error.FFmpegError:
                continue
    return n


def test_a_corrupt_stretch_skips_its_packets_and_decoding_goes_on(corrupt_middle) -> None:
    req = Request(inputs={Modality.RGB: str(corrupt_middle)}, roi=parse_roi(ROI))
    report, _engine = analyze(req)
    expected = _decodable_per_packet(corrupt_middle)
    assert expected > 0.85 * 400  # the bad stretch is short …
    assert report["frames"] == expected  # … and every frame around it is used
    assert report["packets_skipped"] > 0
    assert any("undecodable packets skipped" in w for w in report["warnings"])
    assert not any("truncated" in w for w in report["warnings"])  # skipped is not cut
    assert report["duration_s"] > 39.0  # decoding did not end at the damage
    gap = [w for w in report["windows"] if w["reason"] == "frame_gap"]
    assert gap, report["windows"]  # the windows spanning the hole, as for a timestamp gap
    assert [w for w in report["windows"] if w["accepted"]]  # the others still count


def test_a_clean_file_skips_no_packets(media) -> None:
    report, _engine = analyze(Request(inputs={Modality.RGB: str(media["mp4"])}, roi=parse_roi(ROI)))
    assert report["packets_skipped"] == 0
    assert not any("skipped" in w for w in report["warnings"])


@pytest.mark.parametrize("ext", ["png", "jpg"])
def test_a_still_image_is_not_a_video_exit_3(ext, tmp_path, monkeypatch, capsys) -> None:
    import cv2

    path = tmp_path / f"photo.{ext}"
    cv2.imwrite(str(path), next(breathing_frames(1.0))[1])
    code, _out, err = run_main(monkeypatch, capsys, "analyze", str(path), "--roi", ROI, "-q")
    assert code == EXIT_INPUT, err
    assert_one_line_error(err, path, "still image", "not a video")


def test_a_fifo_and_a_device_are_named_for_what_they_are(tmp_path, monkeypatch, capsys) -> None:
    import os

    fifo = tmp_path / "pipe.mp4"
    os.mkfifo(fifo)
    for path, words in ((fifo, "named pipe"), (Path("/dev/zero"), "character device")):
        code, _out, err = run_main(monkeypatch, capsys, "analyze", str(path), "--roi", ROI, "-q")
        assert code == EXIT_INPUT, err
        assert_one_line_error(err, path, words, "not a regular file")
        assert "empty" not in err


# ------------------------------------------------ issue 24: what a file's clock can say


def _write_timed(path: Path, pts: list[int], time_base: Fraction, **kw) -> Path:
    """The breathing scene (``rr_bpm``, 10 fps content) with the given PTS and stream rate."""
    rate, fmt = kw.pop("rate", 10), kw.pop("fmt", None)
    with av.open(str(path), "w", format=fmt) as out:
        stream = out.add_stream("libx264", rate=rate)
        stream.height, stream.width = 96, 128
        stream.pix_fmt = "yuv420p"
        stream.options = {"qp": "0", "preset": "ultrafast"}
        stream.codec_context.time_base = time_base
        for k, (_t, img) in enumerate(breathing_frames(len(pts) / 10, **kw)):
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            frame.pts, frame.time_base = pts[k], time_base
            out.mux(stream.encode(frame))
        out.mux(stream.encode())
    return path


MS = Fraction(1, 1000)


def test_a_raw_h264_stream_gives_no_rate_without_fps(tmp_path, monkeypatch, capsys) -> None:
    """A 10 fps camera's raw H.264: FFmpeg assumed 25 fps and 12 BPM read as 30 (item 13)."""
    path = _write_timed(
        tmp_path / "cam.h264", list(range(400)), Fraction(1, 10), fmt="h264", rr_bpm=12.0
    )
    code, _out, err = run_main(monkeypatch, capsys, "analyze", str(path), "--roi", ROI, "-q")
    assert code == EXIT_INPUT, err
    assert_one_line_error(err, path, "raw H264 stream", "no times", "--fps")
    assert "declares 10 fps" in err  # the encoder's word, offered, not used
    report, _run = analyze(
        Request({Modality.RGB: str(path)}, roi=parse_roi(ROI), source_options={"fps": 10.0})
    )
    assert report["fps"] == pytest.approx(10.0)
    assert report["rr_bpm"] == pytest.approx(12.0, abs=0.5)


def test_a_400_frame_mjpeg_file_is_a_stream_not_a_still_image(
    tmp_path, monkeypatch, capsys
) -> None:
    import cv2

    path = tmp_path / "cam.mjpeg"
    with path.open("wb") as fh:
        for _t, img in breathing_frames(40.0, rr_bpm=12.0):
            fh.write(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes())
    code, _out, err = run_main(monkeypatch, capsys, "analyze", str(path), "--roi", ROI, "-q")
    assert code == EXIT_INPUT, err
    assert_one_line_error(err, path, "raw MJPEG stream", "--fps")
    assert "still image" not in err
    report, _run = analyze(
        Request({Modality.RGB: str(path)}, roi=parse_roi(ROI), source_options={"fps": 10.0})
    )
    assert report["rr_bpm"] == pytest.approx(12.0, abs=0.5)


def test_fps_out_of_range_is_a_usage_error(media, monkeypatch, capsys) -> None:
    code, _out, err = run_main(
        monkeypatch, capsys, "analyze", str(media["mp4"]), "--roi", ROI, "--fps", "0"
    )
    assert code == 2, err
    assert "--fps" in err and "0 is not in the range 0.5<=x<=1000" in err


@pytest.mark.parametrize(
    ("name", "pts", "rate"),
    [
        ("gap20.mkv", [100 * k + (20_000 if k >= 200 else 0) for k in range(400)], 10),
        ("claim1000.mkv", [100 * k for k in range(400)], 1000),
    ],
)
def test_a_complete_file_is_not_called_truncated(name, pts, rate, tmp_path) -> None:
    """A 20 s timestamp gap, or a stream rate of 1000 fps, is not a cut (low item)."""
    path = _write_timed(tmp_path / name, pts, MS, rate=rate)
    src = open_source(path)
    assert sum(1 for _ in src) == 400
    assert not any("truncated" in w for w in src.warnings), src.warnings


@pytest.mark.parametrize("fmt", ["mpegts", "matroska"])
def test_a_file_corrupted_mid_way_is_not_called_truncated(fmt, tmp_path) -> None:
    ext = {"mpegts": "ts", "matroska": "mkv"}[fmt]
    path = _write_timed(tmp_path / f"clip.{ext}", [100 * k for k in range(400)], MS, fmt=fmt)
    data = bytearray(path.read_bytes())
    n = len(data)
    data[n // 2 : n // 2 + n // 10] = bytes(n // 10)  # a bad stretch the demuxer resyncs past
    path.write_bytes(bytes(data))
    src = open_source(path)
    frames = [f.t for f in src]
    assert len(frames) < 380 and frames[-1] > 39.0  # frames lost inside; the end is there
    assert not any("truncated" in w for w in src.warnings), src.warnings


def test_a_camera_that_changes_resolution_mid_way_is_analysed_throughout(tmp_path) -> None:
    """Two MPEG-TS segments, 128×96 then 256×192 (an adaptive stream, a camera re-set),
    joined as a recorder joins them: every later frame used to be skipped, each with its
    own warning; they are scaled to the first size."""
    import cv2

    frames = list(breathing_frames(50.0))
    parts = []
    for name, scale, ks in (("a.ts", 1, range(0, 200)), ("b.ts", 2, range(200, 500))):
        with av.open(str(tmp_path / name), "w", format="mpegts") as out:
            stream = out.add_stream("libx264", rate=10)
            stream.height, stream.width = 96 * scale, 128 * scale
            stream.pix_fmt = "yuv420p"
            stream.options = {"qp": "0", "preset": "ultrafast"}
            for k in ks:
                img = cv2.resize(frames[k][1], (128 * scale, 96 * scale))
                frame = av.VideoFrame.from_ndarray(img, format="rgb24")
                frame.pts = k
                out.mux(stream.encode(frame))
            out.mux(stream.encode())
        parts.append((tmp_path / name).read_bytes())
    path = tmp_path / "joined.ts"
    path.write_bytes(b"".join(parts))
    report, _run = analyze(Request({Modality.RGB: str(path)}, roi=parse_roi(ROI)))
    late = [w for w in report["windows"] if w["start_s"] >= 20.0]
    assert late and all(w["accepted"] for w in late), report["windows"]
    assert report["rr_bpm"] == pytest.approx(15.0, abs=0.5)
    changed = [w for w in report["warnings"] if "frame size changed" in w]
    assert changed == [
        "frame size changed from 128×96 to 256×192; frames are scaled to the first size"
    ]
