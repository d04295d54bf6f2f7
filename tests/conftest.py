"""Shared fixtures: small simulated videos with known breathing, made once per session."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import av
import numpy as np
import pytest

SHARED_REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


@pytest.fixture(scope="session", autouse=True)
def ctrl_c_is_handled() -> Iterator[None]:
    """Ctrl-C reaches the tests as it reaches a user at a terminal, whatever started pytest.

    A job that a non-interactive shell starts in the background (a CI runner's step, nohup,
    ``make test &``) inherits SIGINT *ignored*, and Python keeps it so: then
    ``_thread.interrupt_main`` does nothing, and the commands the tests start inherit the
    ignored signal too, so every test that ends a live session with Ctrl-C waited for ever
    (issue 25: the MJPEG test under load). With Python's own handler installed here, a
    child gets SIGINT back at its default on exec, as a handled signal always does.
    """
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture(autouse=True)
def own_state_folder(tmp_path_factory: pytest.TempPathFactory, monkeypatch) -> None:
    """rrmon's state (the outboxes, the mission's casualty counter: ``rrmon.sinks.outbox``)
    in a folder of each test's own, for the commands it starts too: a test never numbers
    a user's casualties or replays a user's reports, and each test starts a new mission."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path_factory.mktemp("state")))


@pytest.fixture(scope="session", autouse=True)
def pose_onnx() -> Path:
    """The default pose model's ONNX file (shipped in rrmon: ``rrmon.pose.weights``)."""
    from rrmon.pose.export import ensure_onnx

    return ensure_onnx(None)


@pytest.fixture(scope="session")
def video_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("videos")


@pytest.fixture(scope="session")
def steady_video(video_dir: Path) -> tuple[Path, dict]:
    """40 s of steady breathing at 15 BPM, 640×360 at 15 fps, standing at 2 m."""
    from rrmon.simulate import make_test_video

    path = video_dir / "steady15.mp4"
    truth = make_test_video(path, rate_bpm=15.0, duration_s=40.0, seed=3)
    return path, truth


@pytest.fixture(scope="session")
def protocol_video(video_dir: Path) -> tuple[Path, dict]:
    """The paper's 70 s protocol: normal 0–30 s, breath-hold 30–50 s, deep 50–70 s."""
    from rrmon.simulate import make_test_video

    path = video_dir / "protocol.mp4"
    truth = make_test_video(path, breathing="paper", duration_s=70.0, seed=2)
    return path, truth


def write_video(path: Path, frames: np.ndarray, fps: float = 15.0) -> Path:
    """Encode an (n, h, w, 3) uint8 RGB array as H.264."""
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=int(fps))
        stream.width, stream.height = frames.shape[2], frames.shape[1]
        stream.pix_fmt = "yuv420p"
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path


@pytest.fixture(scope="session")
def empty_scene_video(video_dir: Path) -> Path:
    """20 s of a textured wall with sensor noise and nobody in view."""
    rng = np.random.default_rng(0)
    wall = rng.integers(90, 160, (1, 180, 320, 3)).astype(np.int16)
    noise = rng.integers(-3, 4, (300, 180, 320, 3))
    frames = np.clip(wall + noise, 0, 255).astype(np.uint8)
    return write_video(video_dir / "empty.mp4", frames)


@pytest.fixture
def every_rate_ok(tmp_path: Path) -> str:
    """A ``--config`` whose tolerance (15 BPM) makes every measured minute ``ok``: for the
    tests of where and when casualty reports go, not of how sure a rate is (that is
    ``tests/test_uncertainty.py``'s): an ``uncertain`` minute's report carries no ``rr``."""
    path = tmp_path / "every_rate_ok.yaml"
    path.write_text("rate:\n  ok_tolerance_bpm: 15.0\n")
    return str(path)
