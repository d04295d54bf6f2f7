"""``rrmon monitor`` end to end: bags in both storages, a SPOT light switched off, a loss."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer
from test_live import Stopping
from test_live_data import ROI, breathing_frames, write_bag, write_mp4
from typer.testing import CliRunner

from rrmon.commands import monitor
from rrmon.session import analysis
from rrmon.sources import multi
from rrmon.sources.multi import Pacer


def _app() -> typer.Typer:
    app = typer.Typer()
    monitor.register(app)
    app.command("noop")(lambda: None)  # keep "monitor" a sub-command
    return app


def _run(*args: str) -> str:
    result = CliRunner().invoke(_app(), ["monitor", *args])
    if result.exception is not None:
        raise result.exception
    assert result.exit_code == 0, result.output
    return result.output


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_monitor_on_a_bag_emits_one_update_per_step(tmp_path: Path, storage: str) -> None:
    bag = write_bag(tmp_path / "bag", {"/cam": ("bgr8", breathing_frames(42.0))}, storage)
    out = _run(
        str(bag), "--topic", "/cam", "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"),
        "--out", str(tmp_path / "out"), "--horizon", "12",
    )  # fmt: skip
    updates = _records(tmp_path / "u.jsonl")
    # first kept frame at 3 s (30 discarded at 10 fps): windows end at 18, 23, …, 38 s
    assert [u["window_end_s"] for u in updates] == [18.0, 23.0, 28.0, 33.0, 38.0]
    assert all(u["kind"] == "window" and u["status"] == "ok" for u in updates)
    assert all(abs(u["rolling_rr_bpm"] - 15.0) < 0.5 for u in updates)
    assert [u["rolling_windows"] for u in updates] == [
        1,
        2,
        3,
        3,
        3,
    ]  # windows ending in the last 12 s
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "ok" and report["live"]["updates"] == 5
    assert [w["end_s"] for w in report["windows"]] == [u["window_end_s"] for u in updates]
    assert "session ended (end_of_input)" in out


def test_monitor_replays_a_file_in_real_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    slept: list[float] = []
    fake_clock = [0.0]

    def sleep(s: float) -> None:
        slept.append(s)
        fake_clock[0] += s

    monkeypatch.setattr(  # the command imports ``Pacer`` from rrmon.sources.multi when it runs
        multi,
        "Pacer",
        lambda stream, name: Pacer(stream, name, clock=lambda: fake_clock[0], sleep=sleep),
    )
    video = write_mp4(tmp_path / "v.mp4", breathing_frames(19.0))
    _run(str(video), "--roi", ROI, "--realtime", "--jsonl", str(tmp_path / "u.jsonl"), "-q")
    updates = _records(tmp_path / "u.jsonl")
    assert len(updates) == 1 and updates[0]["window_end_s"] == 18.0
    assert sum(slept) == pytest.approx(18.9)


def test_spot_switches_from_rgb_to_nir_when_the_light_goes_off(tmp_path: Path) -> None:
    topics = {
        "/spot/rgb": ("bgr8", breathing_frames(50.0, level=130.0, dark_from_s=20.0)),
        "/spot/nir": ("mono8", breathing_frames(50.0, level=90.0, rr_bpm=15.0, seed=1)),
    }
    bag = write_bag(tmp_path / "spot", topics, "mcap")
    out = _run(
        "--rgb", f"{bag}:/spot/rgb", "--nir", f"{bag}:/spot/nir", "--platform", "spot",
        "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"), "--json", str(tmp_path / "r.json"),
    )  # fmt: skip
    records = _records(tmp_path / "u.jsonl")
    switches = [r for r in records if r["kind"] == "switch"]
    assert len(switches) == 1 and (switches[0]["from"], switches[0]["to"]) == ("rgb", "nir")
    assert 20.0 <= switches[0]["t_s"] <= 24.0
    windows = [r for r in records if r["kind"] == "window"]
    assert windows[0]["modality"] == "rgb" and windows[-1]["modality"] == "nir"
    nir = [w for w in windows if w["modality"] == "nir"]
    assert nir and all(abs(w["rr_bpm"] - 15.0) < 0.5 for w in nir)
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["modality"] == "nir" and report["live"]["segments"][0]["modality"] == "rgb"
    assert "switched rgb → nir" in out


def test_source_stopping_mid_way_ends_with_a_clean_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(analysis, "open_source", lambda spec, **_: Stopping(26.0))
    out = _run("camera:0", "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"), "--out",
               str(tmp_path / "out"))  # fmt: skip
    records = _records(tmp_path / "u.jsonl")
    assert [r["kind"] for r in records] == ["window", "window", "event", "event"]
    assert records[-1]["status"] == "source_lost"
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "source_lost" and report["live"]["ended_by"] == "source_lost"
    assert "session ended (source_lost)" in out and "source lost" in out


def test_into_a_log_the_monitor_prints_a_line_per_update(tmp_path: Path) -> None:
    """Issue 33, item 19: with stdout not a terminal, before, no row until the end."""
    bag = write_bag(tmp_path / "bag", {"/cam": ("bgr8", breathing_frames(42.0))}, "mcap")
    out = _run(str(bag), "--topic", "/cam", "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"))
    rows = [line for line in out.splitlines() if line.startswith("t=")]
    assert [r.split("  ")[1] for r in rows] == [
        f"window {e - 15}–{e} s" for e in (18, 23, 28, 33, 38)
    ]
    assert all("accepted" in r and r.endswith("ok  rgb") for r in rows)


def test_the_monitor_explains_the_reasons_its_rows_showed(tmp_path: Path) -> None:
    """Issue 33, item 21: a rejected row's reason code, explained at the end."""
    bag = write_bag(
        tmp_path / "bag", {"/cam": ("bgr8", breathing_frames(27.0, rr_bpm=0.0))}, "mcap"
    )
    out = _run(str(bag), "--topic", "/cam", "--roi", ROI)
    rows = [line.split("  ")[3] for line in out.splitlines() if line.startswith("t=")]
    codes = [r for r in rows if r != "accepted"]
    assert codes, out
    foot = out[out.index("reasons (`rrmon explain REASON`") :].splitlines()[1:]
    assert [line.split(":")[0].strip() for line in foot] == list(dict.fromkeys(codes))


def test_the_monitor_updates_carry_the_latest_heart_rate(tmp_path: Path) -> None:
    from test_pulse_engine import skin_frames

    # the skin patch fills the ROI (0.2–0.8 of 128 × 96), pulsing at 72 BPM, 30 fps
    frames = (
        (f.t, f.image.astype("uint8"))
        for f in skin_frames(72.0, seconds=22.0, shape=(96, 128), patch=(26, 19, 102, 77))
    )
    video = write_mp4(tmp_path / "skin.mp4", frames, fps=30)
    _run(str(video), "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"),
         "--out", str(tmp_path / "out"))  # fmt: skip
    updates = [u for u in _records(tmp_path / "u.jsonl") if u["kind"] == "window"]
    assert updates
    last = updates[-1]
    assert {"hr_bpm", "hr_10s_bpm", "hr_status", "hr_reason", "hr_flags"} <= set(last)
    assert last["hr_status"] == "ok" and abs(last["hr_10s_bpm"] - 72.0) <= 2.0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["hr_status"] == "ok" and report["hr_windows"]
