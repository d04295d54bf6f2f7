"""Exit codes of the command line (issue 17, items 4 and 5).

Usage errors found by the argument parser (typer, which carries its own copy of click)
exit 2 as the README promises, not 4 ("internal error"); Ctrl-C exits 130 with one line
saying what was kept, in every command, also when it arrives in the middle of the work.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_faults_input import run_main
from test_live_data import ROI, breathing_frames, write_mp4

from rrmon.errors import EXIT_USAGE

EXIT_INTERRUPTED = 130  # the shell convention for SIGINT


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_mp4(tmp_path_factory.mktemp("exit") / "v.mp4", breathing_frames(20.0))


USAGE_ERRORS = {
    "unknown option": ("analyze", "{video}", "--bogus"),
    "unknown command": ("bogus",),
    "unknown subcommand": ("telemetry", "bogus"),
    "value below its minimum": ("evaluate", "m.csv", "--out", "o", "--workers", "0"),
    "not a number": ("monitor", "{video}", "--horizon", "abc"),
    "missing option value": ("analyze", "{video}", "--out"),
    "missing argument": ("simulate",),
    "not an integer": ("simulate", "o.mp4", "--seed", "x"),
}


@pytest.mark.parametrize("kind", sorted(USAGE_ERRORS))
def test_usage_errors_exit_2_with_clicks_message(kind, video, monkeypatch, capsys) -> None:
    args = [a.format(video=video) for a in USAGE_ERRORS[kind]]
    code, _out, err = run_main(monkeypatch, capsys, *args)
    assert code == EXIT_USAGE, (kind, code, err)
    assert "internal error" not in err and "Traceback" not in err
    assert "Error" in err  # click's own message, e.g. "No such option: --bogus"


RANGED_OPTIONS = {  # every number option with a range (issue 33, low items)
    "--heading": ("monitor", "{video}", "--roi", ROI, "--heading"),
    "--fps": ("analyze", "{video}", "--fps"),
    "--max-people": ("analyze", "{video}", "--people", "all", "--max-people"),
    "--duration": ("evaluate", "m.csv", "--out", "o", "--duration"),
    "--grid-scale": ("evaluate", "m.csv", "--out", "o", "--grid-scale"),
}


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
@pytest.mark.parametrize("name", sorted(RANGED_OPTIONS))
def test_ranged_options_refuse_nan_and_inf_as_not_a_number(
    name, value, video, monkeypatch, capsys
) -> None:
    """``--heading nan`` was "Input should be less than or equal to 360"; ``--duration inf``
    was taken."""
    args = [a.format(video=video) for a in RANGED_OPTIONS[name]]
    code, _out, err = run_main(monkeypatch, capsys, *args, value)
    assert code == EXIT_USAGE, err
    assert "Traceback" not in err
    assert f"'{name}'" in err and f"'{value}' is not a" in err and "number" in err, err


@pytest.mark.parametrize(
    ("args", "shown"),
    [
        (
            ("monitor", "{video}", "--roi", ROI, "--heading", "400"),
            "400 is not in the range 0<=x<=360",
        ),
        (("analyze", "{video}", "--fps", "0.1"), "0.1 is not in the range 0.5<=x<=1000.0"),
        (("analyze", "{video}", "--max-people", "3.5"), "'3.5' is not a whole number"),
        (("evaluate", "m.csv", "--duration", "10"), "10 is not in the range x>=16.0"),
    ],
)
def test_ranged_options_still_refuse_values_out_of_range(
    args, shown, video, monkeypatch, capsys
) -> None:
    code, _out, err = run_main(monkeypatch, capsys, *(a.format(video=video) for a in args))
    assert code == EXIT_USAGE, err
    assert shown in err, err


def test_help_and_a_clean_run_still_exit_0(video, monkeypatch, capsys) -> None:
    assert run_main(monkeypatch, capsys, "--help")[0] == 0
    assert run_main(monkeypatch, capsys, "analyze", "--help")[0] == 0
    assert run_main(monkeypatch, capsys, "analyze", str(video), "--roi", ROI, "-q")[0] == 0


# --- Ctrl-C ------------------------------------------------------------------------


def _open_files(pid: int) -> list[str]:
    fds = Path(f"/proc/{pid}/fd")
    names = []
    for fd in list(fds.iterdir()) if fds.exists() else []:
        try:
            names.append(os.readlink(fd))
        except OSError:
            continue
    return names


def _interrupt_when(proc: subprocess.Popen, busy, timeout: float = 120.0) -> tuple[int, str, str]:
    """Send Ctrl-C (SIGINT to the process group, as a terminal does) once ``busy()``."""
    deadline = time.monotonic() + timeout
    while not busy():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"the command ended before it was interrupted:\n{out}\n{err}")
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    import rrmon

    src = str(Path(rrmon.__file__).resolve().parents[1])  # this rrmon, whatever the cwd
    return subprocess.Popen(
        [sys.executable, "-m", "rrmon", *args],
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": src},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, like a shell job
    )


def _one_line(err: str, after_progress: bool = False) -> str:
    """The one line of stderr (after a progress bar's last state, where one is drawn)."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1 or (after_progress and len(lines) == 2), err
    return lines[-1]


@pytest.fixture(scope="module")
def long_video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A long recording, so that an interrupt lands while the analysis runs."""
    return write_mp4(tmp_path_factory.mktemp("long") / "long.mp4", breathing_frames(240.0))


@pytest.mark.slow
def test_ctrl_c_in_analyze_exits_130_and_says_nothing_was_written(long_video, tmp_path) -> None:
    proc = _start("analyze", str(long_video), "--out", "o", "--json", "r.json", cwd=tmp_path)
    code, _out, err = _interrupt_when(proc, lambda: str(long_video) in _open_files(proc.pid))
    assert code == EXIT_INTERRUPTED
    assert _one_line(err) == "interrupted; nothing written"
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_ctrl_c_in_simulate_exits_130(tmp_path) -> None:
    out = tmp_path / "sim.mp4"
    proc = _start(
        "simulate", str(out), "--duration", "120", "--resolution", "320x180", "--fps", "10",
        cwd=tmp_path,
    )  # fmt: skip

    def rendering() -> bool:  # the encoder has a file open in the output folder
        return any(name.startswith(str(tmp_path)) for name in _open_files(proc.pid))

    code, _out, err = _interrupt_when(proc, rendering)
    assert code == EXIT_INTERRUPTED
    line = _one_line(err)
    assert line.startswith("interrupted;") and str(out) in line, line


@pytest.mark.slow
def test_ctrl_c_in_evaluate_exits_130_and_writes_no_tables(long_video, tmp_path) -> None:
    (tmp_path / "m.csv").write_text(f"path,modality,platform\n{long_video},rgb,generic\n")
    proc = _start("evaluate", "m.csv", "--out", "study", "--workers", "1", cwd=tmp_path)

    def working() -> bool:  # a worker process has the session's video open
        kids = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
        pids = [int(p) for p in kids.read_text().split()] if kids.exists() else []
        pids += [int(g) for p in pids for g in _children(p)]
        return any(str(long_video) in _open_files(p) for p in pids)

    code, _out, err = _interrupt_when(proc, working)
    assert code == EXIT_INTERRUPTED
    line = _one_line(err, after_progress=True)
    assert line.startswith("interrupted;") and "no tables written" in line, line
    assert not (tmp_path / "study" / "sessions.csv").exists()


def _children(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return []


# --- SIGTERM and the process pool (issue 24, items 8 and 9) --------------------------

EXIT_TERMINATED = 143  # 128 + SIGTERM: a run that SIGTERM ended says so


def _wait_for(predicate, proc: subprocess.Popen, timeout: float = 180.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"the command ended before it was signalled:\n{out}\n{err}")
        time.sleep(0.05)


@pytest.mark.slow
def test_sigterm_ends_a_monitor_session_as_ctrl_c_does(long_video, tmp_path) -> None:
    """Item 8: SIGTERM gave exit 143, no summary and no report."""
    import json

    jsonl, report = tmp_path / "u.jsonl", tmp_path / "r.json"
    proc = _start(
        "monitor", str(long_video), "--roi", ROI, "--jsonl", str(jsonl), "--json", str(report),
        "-q", "--realtime", cwd=tmp_path,
    )  # fmt: skip
    _wait_for(lambda: jsonl.exists() and jsonl.read_text().count("\n") >= 1, proc)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err  # as after Ctrl-C: the session ended, its report written
    assert "session ended (interrupted)" in out and "Traceback" not in err
    assert json.loads(report.read_text())["live"]["ended_by"] == "interrupted"


@pytest.fixture(scope="module")
def other_video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A second long recording (its own content: the cache keys sessions by content)."""
    return write_mp4(
        tmp_path_factory.mktemp("other") / "other.mp4", breathing_frames(240.0, seed=1)
    )


def _descendants(pid: int) -> list:
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _survivors(procs: list, timeout: float = 60.0) -> list[int]:
    """The processes among ``procs`` still running after ``timeout`` seconds."""
    import psutil

    _gone, alive = psutil.wait_procs(procs, timeout=timeout)
    for p in alive:  # do not leave them to the next test
        p.kill()
    return [p.pid for p in alive]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("how", "code"), [("SIGTERM", EXIT_TERMINATED), ("Ctrl-C", EXIT_INTERRUPTED)]
)
def test_a_signal_to_evaluate_stops_every_worker(how, code, long_video, other_video, tmp_path):
    """Item 9: SIGTERM orphaned the forkserver and both workers; Ctrl-C printed the workers'
    tracebacks (and once "internal error: release unlocked lock")."""
    (tmp_path / "m.csv").write_text(
        f"path,modality,platform\n{long_video},rgb,generic\n{other_video},rgb,generic\n"
    )
    proc = _start("evaluate", "m.csv", "--out", "study", "--workers", "2", cwd=tmp_path)

    def both_working() -> bool:  # each worker has its session's video open
        videos = (str(long_video), str(other_video))
        opened = [_open_files(p.pid) for p in _descendants(proc.pid)]
        return all(any(v in names for names in opened) for v in videos)

    _wait_for(both_working, proc)
    procs = _descendants(proc.pid)  # the forkserver, the workers, the resource tracker
    if how == "SIGTERM":
        proc.send_signal(signal.SIGTERM)
    else:
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal sends it: to every process
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err and "internal error" not in err, err
    line = _one_line(err, after_progress=True)
    assert line.startswith("interrupted;") and "no tables written" in line, line
    assert _survivors(procs) == []
    assert (tmp_path / "study" / "cache").is_dir()  # the cache is kept for a resume


@pytest.mark.slow
def test_sigterm_in_simulate_leaves_no_temporaries(tmp_path) -> None:
    """Low item: hidden 0-byte temporaries stayed after SIGTERM."""
    out = tmp_path / "sim.mp4"
    proc = _start(
        "simulate", str(out), "--duration", "120", "--resolution", "320x180", "--fps", "10",
        cwd=tmp_path,
    )  # fmt: skip
    _wait_for(lambda: any(n.startswith(str(tmp_path)) for n in _open_files(proc.pid)), proc)
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_TERMINATED, err
    assert _one_line(err).startswith("interrupted;")
    assert list(tmp_path.iterdir()) == []


def test_simulate_honours_the_umask(tmp_path, monkeypatch, capsys) -> None:
    """Low item: the video and its truth were 0600 whatever the umask."""
    old = os.umask(0o022)
    try:
        out = tmp_path / "s.mp4"
        args = ("simulate", str(out), "--duration", "16", "--resolution", "160x90", "--fps", "8")
        code, _o, err = run_main(monkeypatch, capsys, *args)
    finally:
        os.umask(old)
    assert code == 0, err
    assert {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()} == {
        "s.mp4": 0o644, "s.json": 0o644,
    }  # fmt: skip


# --- a closed standard output (issue 24, item 12) ------------------------------------


def test_a_closed_stdout_does_not_lose_the_report(video, tmp_path) -> None:
    """``analyze … --json r.json -q | head -1``: exit 1, no message, r.json not written."""
    proc = _start("analyze", str(video), "--roi", ROI, "--json", "r.json", "-q", cwd=tmp_path)
    proc.stdout.close()  # the reader has gone before the first line
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 0, err
    assert err == ""
    assert (tmp_path / "r.json").is_file()


# --- low items of issue 24: a clear message and exit 2/3, never "internal error" ------

LONG = "a" * 300


@pytest.mark.parametrize(
    ("args", "code", "words"),
    [
        (("analyze", "{video}", "--device", "tpu", "-q"), 2, "--device tpu"),
        (("monitor", "{video}", "--roi", ROI, "--ros-namespace", "bad ns"), 2, "not a ROS 2 name"),
        (("analyze", "{video}", "--pose-model", "{video}", "-q"), 2, "pose model"),
        (("analyze", "{video}", "--pose-model", "{tmp}", "-q"), 2, "pose model"),
        (("telemetry", "plot", "{video}"), 3, "not an rrmon telemetry CSV"),
        (("telemetry", "compare", "{video}", "--out", "{tmp}/x.txt"), 2, "a figure is written"),
        (("demo", "--out", "{video}"), 2, "is a file, not a folder"),
        (("analyze", "{video}", "--roi", ROI, "--out", "{tmp}/" + LONG), 2, "the name is 300"),
        (("simulate", "{tmp}/" + LONG + ".mp4"), 2, "the name is 304"),
        (("analyze", "{video}", "--people", "all", "--roi", ROI), 2, "--people all"),
    ],
)
def test_low_items_are_usage_or_input_errors(
    args, code, words, video, tmp_path, monkeypatch, capsys
):
    names = {"video": video, "tmp": tmp_path}
    got, out, err = run_main(monkeypatch, capsys, *(a.format(**names) for a in args))
    assert got == code, err
    assert "internal error" not in err and "Traceback" not in err
    assert words in err, err
    assert "RR:" not in out  # refused before any analysis


def test_a_too_long_json_name_fails_before_the_analysis(video, tmp_path, monkeypatch, capsys):
    """A 256-character name: exit 2 at once (was exit 5 after the analysis, for 250)."""
    code, out, err = run_main(
        monkeypatch, capsys, "analyze", str(video), "--roi", ROI, "--json",
        str(tmp_path / ("b" * 251 + ".json")), "-q",
    )  # fmt: skip
    assert code == EXIT_USAGE and "the name is 256 bytes long" in err and "RR:" not in out
    fits = tmp_path / ("b" * 250 + ".json")  # 255 bytes: the longest a name may be
    code, _out, err = run_main(
        monkeypatch, capsys, "analyze", str(video), "--roi", ROI, "--json", str(fits), "-q"
    )
    assert code == 0, err
    assert fits.is_file() and [p.name for p in tmp_path.iterdir()] == [fits.name]


@pytest.mark.parametrize(
    ("args", "shown"),
    [
        (("analyze", "localhost:abc", "-q"), "localhost:abc"),
        (("analyze", "camera:abc", "-q"), "camera:abc"),
        (("analyze", "x:smile:.mp4", "-q"), "x:smile:.mp4"),
        (("analyze", "[bold]x[/].mp4", "-q"), "[bold]x[/].mp4"),
        (("analyze", "{video}", "--device", "cuda:abc", "-q"), "cuda:abc"),
    ],
)
def test_messages_show_the_users_text_as_given(args, shown, video, monkeypatch, capsys):
    """Rich read ``:abc:`` as an emoji code (``localhost🔤``) and ``[bold]`` as markup."""
    _code, _out, err = run_main(monkeypatch, capsys, *(a.format(video=video) for a in args))
    assert shown in err, err


def test_an_existing_mcap_is_one_error_without_a_warning(video, tmp_path, monkeypatch, capsys):
    existing = tmp_path / "x.mcap"
    existing.write_bytes(b"mine")
    code, _out, err = run_main(
        monkeypatch, capsys, "monitor", str(video), "--roi", ROI, "--mcap", str(existing), "-q"
    )
    assert code == EXIT_USAGE and "never overwrites" in err
    assert "warning" not in err and existing.read_bytes() == b"mine"


def test_simulate_grid_does_not_replace_a_users_manifest(tmp_path, monkeypatch, capsys) -> None:
    grid = tmp_path / "g"
    grid.mkdir()
    (grid / "manifest.csv").write_text("path,modality\nmine.mp4,rgb\n")
    args = ("evaluate", "--simulate-grid", str(grid), "--grid-scale", "0.01", "--duration", "16")
    code, _out, err = run_main(monkeypatch, capsys, *args, "--resolution", "160x90")
    assert code == EXIT_USAGE and "--force" in err, err
    assert (grid / "manifest.csv").read_text() == "path,modality\nmine.mp4,rgb\n"
    assert sorted(p.name for p in grid.iterdir()) == ["manifest.csv"]


@pytest.mark.slow
def test_sigterm_while_simulating_a_grid_stops_at_once_and_cleans_up(tmp_path) -> None:
    """Own hostile case: the grid's pool ran every queued render to the end after
    SIGTERM (minutes), and the renders it killed left hidden temporaries."""
    grid = tmp_path / "g"
    proc = _start(
        "evaluate", "--simulate-grid", str(grid), "--grid-scale", "0.02", "--duration", "60",
        "--resolution", "320x180", "--workers", "2", cwd=tmp_path,
    )  # fmt: skip

    def rendering() -> bool:  # a worker has a temporary video open in the grid's folder
        opened = [_open_files(p.pid) for p in _descendants(proc.pid)]
        return any(str(grid / "videos") in name for names in opened for name in names)

    _wait_for(rendering, proc)
    procs = _descendants(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=60)  # 63 renders would take many minutes
    assert proc.returncode == EXIT_TERMINATED, err
    assert "Traceback" not in err and "interrupted while simulating" in err
    assert _survivors(procs) == []
    assert [p.name for p in (grid / "videos").iterdir() if p.name.startswith(".")] == []
