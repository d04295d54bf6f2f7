"""Outputs never destroy inputs, are checked before any work, and are written as a set
(issue 17, items 1, 8 and the file mode of item 11).

Every command is run through ``rrmon.cli.main`` in this process; "before any work" is
proven by replacing the analysis (or the session opening) with a function that fails
the test if it is reached.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

import pytest
from test_faults_input import run_main
from test_live_data import ROI, breathing_frames, write_mp4

from rrmon.outputs import atomic
from rrmon.outputs.atomic import write_json

USAGE, OUTPUT = 2, 5


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the breathing test scene (two windows with a fixed ROI)."""
    return write_mp4(tmp_path_factory.mktemp("dest") / "clip.mp4", breathing_frames(20.0))


@pytest.fixture
def v(clip: Path, tmp_path: Path) -> Path:
    """A copy of the clip in this test's folder, as ``cp base.mp4 v.mp4`` in the issue."""
    path = tmp_path / "v.mp4"
    path.write_bytes(clip.read_bytes())
    return path


def _no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every way into the work fail the test: the check must come first."""
    from rrmon.evaluate import study
    from rrmon.session import analysis

    def work(*_a: object, **_k: object) -> None:
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr(analysis, "analyze", work)
    monkeypatch.setattr(analysis, "open_inputs", work)
    monkeypatch.setattr(study, "run_jobs", work)


def _one_error(err: str, *words: str) -> str:
    """The one error line (notices about replaced files may precede it)."""
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning:")]
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


# --- item 1: an output never replaces an input ---------------------------------------


@pytest.mark.parametrize(
    "args",
    [
        ("analyze", "{v}", "--json", "{v}"),
        ("analyze", "{v}", "--telemetry", "{v}"),
        ("analyze", "{v}", "--roi", ROI, "--json", "{link}"),  # a hard link to the input
        ("analyze", "{v}", "--roi", ROI, "--json", "{sym}"),  # a symbolic link to it
        ("analyze", "{d}/windows.csv", "--roi", ROI, "--out", "{d}"),  # inside --out
        ("analyze", "{v}", "--config", "{d}/report.json", "--out", "{d}"),
        ("monitor", "{v}", "--jsonl", "{v}"),
        ("monitor", "{v}", "--json", "{v}"),
        ("monitor", "{v}", "--telemetry", "{v}"),
    ],
)
def test_an_output_naming_an_input_is_refused_before_any_work(
    args, v: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    (tmp_path / "d").mkdir()
    for name in ("windows.csv", "report.json"):  # inputs that happen to sit in --out
        (tmp_path / "d" / name).write_bytes(v.read_bytes())
    os.link(v, tmp_path / "link.json")
    (tmp_path / "sym.json").symlink_to(v)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    names = {"v": v, "link": tmp_path / "link.json", "sym": tmp_path / "sym.json"}
    names["d"] = tmp_path / "d"
    _no_work(monkeypatch)
    code, _out, err = run_main(monkeypatch, capsys, *(a.format(**names) for a in args))
    assert code == USAGE, err
    _one_error(err, "would overwrite the input")
    assert {p: p.read_bytes() for p in before} == before  # every input intact


def test_evaluate_out_holding_its_manifest_is_refused(v: Path, tmp_path: Path, monkeypatch, capsys):
    study_dir = tmp_path / "study"
    study_dir.mkdir()
    manifest = study_dir / "sessions.csv"  # the name evaluate writes its results to
    manifest.write_text(f"path,modality\n{v},rgb\n")
    _no_work(monkeypatch)
    code, _out, err = run_main(
        monkeypatch, capsys, "evaluate", str(manifest), "--out", str(study_dir)
    )
    assert code == USAGE, err
    _one_error(err, "would overwrite the input", "sessions.csv")
    assert manifest.read_text() == f"path,modality\n{v},rgb\n"


def test_evaluate_out_holding_a_listed_belt_file_is_refused(
    v: Path, tmp_path: Path, monkeypatch, capsys
):
    out = tmp_path / "results"
    out.mkdir()
    (out / "windows.csv").write_text("time,belt\n0,0\n")  # a belt recording of the study
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"path,modality,reference_signal\n{v},rgb,results/windows.csv\n")
    _no_work(monkeypatch)
    code, _out, err = run_main(monkeypatch, capsys, "evaluate", str(manifest), "--out", str(out))
    assert code == USAGE, err
    _one_error(err, "windows.csv")


def test_simulate_out_naming_the_person_photo_is_refused(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    from rrmon.simulate.person import PHOTOS

    photo = tmp_path / "me.json"  # the truth sidecar of OUT me.mp4
    photo.write_bytes((PHOTOS / "bus.jpg").read_bytes())
    hard = tmp_path / "hard.mp4"
    os.link(photo, hard)
    for out in ("me.mp4", str(hard)):
        code, _o, err = run_main(
            monkeypatch, capsys, "simulate", str(tmp_path / out), "--person", str(photo),
            "--duration", "16", "--resolution", "160x90",
        )  # fmt: skip
        assert code == USAGE, err
        _one_error(err, "would overwrite the input")
    assert photo.read_bytes() == (PHOTOS / "bus.jpg").read_bytes()


def test_telemetry_plot_onto_its_csv_is_refused(tmp_path: Path, monkeypatch, capsys) -> None:
    csv = tmp_path / "t.csv"
    csv.write_text("time_s,stage\n0,x\n")
    code, _o, err = run_main(monkeypatch, capsys, "telemetry", "plot", str(csv), "--out", str(csv))
    assert code == USAGE, err
    _one_error(err, "would overwrite the input")
    assert csv.read_text() == "time_s,stage\n0,x\n"


def test_two_outputs_naming_one_file_are_refused(v: Path, tmp_path: Path, monkeypatch, capsys):
    _no_work(monkeypatch)
    code, _o, err = run_main(
        monkeypatch, capsys, "analyze", str(v), "--json", str(tmp_path / "t.csv"),
        "--telemetry", str(tmp_path / "t.csv"),
    )  # fmt: skip
    assert code == USAGE, err
    _one_error(err, "both write")


def test_replacing_a_previous_runs_output_is_said(v: Path, tmp_path: Path, monkeypatch, capsys):
    out, js = tmp_path / "o", tmp_path / "r.json"
    args = ("analyze", str(v), "--roi", ROI, "--out", str(out), "--json", str(js), "-q")
    code, _o, err = run_main(monkeypatch, capsys, *args)
    assert code == 0 and "replacing" not in err, err
    code, _o, err = run_main(monkeypatch, capsys, *args)
    assert code == 0, err
    assert f"replacing {js} (--json)" in err
    assert (
        f"replacing the previous run's report.json, windows.csv, signals.png, roi.png in {out}"
        in err.replace("\n", " ").replace("  ", " ")
    )


# --- item 8: every output location checked before any work ----------------------------


def test_unwritable_locations_exit_2_before_any_work(v: Path, tmp_path: Path, monkeypatch, capsys):
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    (tmp_path / "folder").mkdir()
    cases = [
        (("--out", str(a_file)), "is a file, not a folder"),
        (("--json", str(tmp_path / "folder")), "is a folder"),
        (("--json", str(a_file / "sub" / "r.json")), "is a file"),  # parent cannot be made
        (("--out", str(a_file / "o")), "is a file"),
        (("--out", "/proc/rrmon-out"), "not writable"),  # read-only even for root
        (("--json", "/proc/rrmon/r.json"), "not writable"),
        (("--telemetry", "/dev/null"), "character device"),  # would be replaced by a rename
        (("--telemetry", str(tmp_path / "folder")), "is a folder"),
    ]
    _no_work(monkeypatch)
    for opts, words in cases:
        code, _o, err = run_main(monkeypatch, capsys, "analyze", str(v), "--roi", ROI, *opts)
        assert code == USAGE, (opts, err)
        _one_error(err, words, opts[0])
    for opts, _words in cases[:2]:
        code, _o, err = run_main(monkeypatch, capsys, "monitor", str(v), "--roi", ROI, *opts)
        assert code == USAGE, (opts, err)
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"path,modality\n{v},rgb\n")
    code, _o, err = run_main(monkeypatch, capsys, "evaluate", str(manifest), "--out", str(a_file))
    assert code == USAGE, err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_exits_2(v: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, _o, err = run_main(monkeypatch, capsys, "analyze", str(v), "--out", str(ro))
        assert code == USAGE, err
        _one_error(err, "not writable")
    finally:
        ro.chmod(0o755)


def test_a_read_only_file_system_is_named(v: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    from rrmon.outputs import destinations

    def erofs(*_a: object, **_k: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(destinations.tempfile, "mkstemp", erofs)
    code, _o, err = run_main(monkeypatch, capsys, "analyze", str(v), "--out", str(tmp_path / "o"))
    assert code == USAGE, err
    _one_error(err, "read-only file system")


def _full_disk_on(monkeypatch: pytest.MonkeyPatch, call: int) -> None:
    """``fsync`` fails with ENOSPC from its ``call``-th use on (the N-th file written)."""
    real, seen = os.fsync, [0]

    def fsync(fd: int) -> None:
        seen[0] += 1
        if seen[0] >= call:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fd)

    monkeypatch.setattr(atomic.os, "fsync", fsync)


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_full_disk_keeps_the_previous_set_and_prints_the_result(
    v: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    out, js = tmp_path / "o", tmp_path / "r.json"
    args = ("analyze", str(v), "--roi", ROI, "--out", str(out), "--json", str(js), "-q")
    assert run_main(monkeypatch, capsys, *args)[0] == 0
    (out / "telemetry.png").write_bytes(b"an older run's figure")
    before, before_json = _tree(out), js.read_bytes()
    _full_disk_on(monkeypatch, call=3)  # r.json and report.json written, windows.csv not
    code, stdout, err = run_main(monkeypatch, capsys, *args)
    assert code == OUTPUT, err
    assert "RR:" in stdout and "status: ok" in stdout  # the result is not lost
    _one_error(err, "No space left on device", str(out), "previous files there are unchanged")
    assert _tree(out) == before and js.read_bytes() == before_json  # nothing mixed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "r.json", "v.mp4"]  # no temporaries


def test_a_png_that_cannot_be_written_is_an_output_error(
    v: Path, tmp_path: Path, monkeypatch, capsys
):
    import cv2

    monkeypatch.setattr(cv2, "imwrite", lambda *_a, **_k: False)  # what OpenCV does on ENOSPC
    out = tmp_path / "o"
    code, stdout, err = run_main(
        monkeypatch, capsys, "analyze", str(v), "--roi", ROI, "--out", str(out), "-q"
    )
    assert code == OUTPUT and "status:" in stdout, err
    assert not out.exists() or _tree(out) == {}


def test_a_set_replaces_the_previous_one_and_removes_its_leftovers(tmp_path: Path) -> None:
    from rrmon.outputs.atomic import FileSet

    (tmp_path / "report.json").write_text("old")
    (tmp_path / "telemetry.png").write_text("old")
    (tmp_path / "notes.txt").write_text("the user's")  # not ours: never touched
    with FileSet(tmp_path, previous=("report.json", "telemetry.png")) as files:
        write_json(files.path("report.json"), {"new": True})
        assert (tmp_path / "report.json").read_text() == "old"  # nothing visible yet
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "report.json"]
    assert files.written == [tmp_path / "report.json"]


def test_monitor_full_disk_on_jsonl_still_reports_and_exits_5(
    v: Path, tmp_path: Path, monkeypatch, capsys
):
    from rrmon.sinks import jsonl
    from rrmon.sinks.jsonl import JsonlSink

    class FillsUp:
        """The sink's file: the disk is full from the first record on."""

        def __init__(self, fh) -> None:
            self.fh, self.n = fh, 0

        def write(self, text: str) -> int:
            self.n += 1
            if self.n > 0:
                raise OSError(errno.ENOSPC, "No space left on device")
            return self.fh.write(text)

        def __getattr__(self, name: str):
            return getattr(self.fh, name)

    def sink(path: Path) -> JsonlSink:
        s = JsonlSink(path)
        s._fh = FillsUp(s._fh)
        return s

    monkeypatch.setattr(jsonl, "JsonlSink", sink)  # the command imports it when it runs
    js = tmp_path / "r.json"
    code, stdout, err = run_main(
        monkeypatch, capsys, "monitor", str(v), "--roi", ROI, "--jsonl", str(tmp_path / "u.jsonl"),
        "--json", str(js), "-q",
    )  # fmt: skip
    assert code == OUTPUT, err
    assert "session ended" in stdout and "status:" in stdout
    assert "writing stopped after 0 records" in err and "No space left" in err
    import json

    report = json.loads(js.read_text())
    assert any("writing stopped" in w for w in report["warnings"])


# --- item 11: files get the user's umask, not mkstemp's 0600 ------------------------


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_written_files_follow_the_umask(mask: int, tmp_path: Path) -> None:
    from rrmon.outputs.report import write_windows_csv

    old = os.umask(mask)
    try:
        single = write_json(tmp_path / "r.json", {})
        csv = write_windows_csv(tmp_path / "o" / "windows.csv", {"windows": []})
    finally:
        os.umask(old)
    for path in (single, csv):
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path
