"""``rrmon evaluate`` end to end on small simulated sessions: local workers, Dask, cache.

The videos are tiny (320×180, 10 fps, 24 s: two 15 s windows) so that the whole file
runs in well under a minute on two cores with the bundled yolo11n-pose on the CPU.
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from rrmon.breathing.aggregate import STATUSES
from rrmon.commands import evaluate as evaluate_cmd
from rrmon.errors import InputError
from rrmon.evaluate import Options, evaluate, runner, study
from rrmon.simulate import make_test_video

pytestmark = pytest.mark.slow

SESSIONS = (  # modality, platform, distance, pose, environment
    ("rgb", "A", 2, "standing", "indoor-lit"),
    ("nir", "A", 4, "seated", "indoor-dark"),
    ("thermal", "A", 2, "standing", "outdoor-dark"),
    ("lowlight", "B", 6, "lying", "indoor-dark"),
)


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four simulated sessions (steady 15 BPM, truth in the sidecars), one corrupt video."""
    root = tmp_path_factory.mktemp("study")
    for i, (mod, _, dist, pose, env) in enumerate(SESSIONS):
        make_test_video(
            root / f"{mod}.mp4",
            rate_bpm=15.0,
            duration_s=24.0,
            resolution=(320, 180),
            fps=10.0,
            modality=mod,
            distance_m=dist,
            pose=pose,
            environment=env,
            seed=i,
        )
    (root / "corrupt.mp4").write_bytes((root / "rgb.mp4").read_bytes()[:3000])
    (root / "fast.yaml").write_text("pose:\n  imgsz: 320\n")  # the frames are 320 wide
    return root


def _manifest(root: Path, name: str, rows: list[str]) -> Path:
    header = "path,modality,platform,distance_m,pose,environment,subject,site"
    path = root / name
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _rows(mods: tuple[str, ...]) -> list[str]:
    return [
        f"{m}.mp4,{m},{p},{d},{pose},{env},s1,lab" for m, p, d, pose, env in SESSIONS if m in mods
    ]


def _sessions_csv(out: Path) -> dict[str, dict[str, str]]:
    with (out / "sessions.csv").open() as fh:
        return {r["line"]: r for r in csv.DictReader(fh)}


def test_local_workers_with_broken_rows_then_cached_rerun(
    videos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rows = _rows(("rgb", "nir", "thermal", "lowlight"))
    rows += [
        "missing.mp4,rgb,B,2,standing,indoor-lit,s2,lab",
        "corrupt.mp4,rgb,C,4,seated,indoor-lit,s2,lab",
        "rgb.mp4,sonar,A,2,standing,indoor-lit,s2,lab",
    ]
    manifest = _manifest(videos, "local.csv", rows)
    out = tmp_path / "out"
    summary = evaluate(manifest, out, Options(workers=2, config_file=videos / "fast.yaml"))

    assert (summary.sessions, summary.computed, summary.cached) == (7, 5, 0)
    assert summary.failed == 3 and [p.line for p in summary.bad_rows] == [8]
    by_line = _sessions_csv(out)
    assert set(by_line) == {str(i) for i in range(2, 9)}
    for line in "2345":
        r = by_line[line]
        assert r["state"] == "analysed" and r["status"] in STATUSES
        assert r["reference_source"] == "sidecar"
        assert float(r["reference_rr_bpm"]) == pytest.approx(15.0, abs=0.5)
        assert r["site"] == "lab" and r["pose.model"] == "yolo11n-pose.onnx"
    rgb = by_line["2"]
    assert rgb["status"] == "ok" and abs(float(rgb["rr_bpm"]) - 15.0) < 1.5
    assert "no such file" in by_line["6"]["error"]
    assert "not a readable video" in by_line["7"]["error"]
    assert by_line["8"]["error"].startswith("manifest line 8: modality")
    for name in (
        "windows.csv",
        "tables.md",
        "table1_dataset.md",
        "table2_sqi_validity.csv",
        "table3_envelope.md",
        "table5_reference.md",
        "bland_altman.png",
        "scatter.png",
        "signals.png",
    ):
        assert (out / name).is_file(), name
    assert "| RGB / A,B,C | 2 | 1 | 0 | 3 |" in (out / "table1_dataset.md").read_text()

    # re-running is a no-op: nothing is analysed and no worker is started
    def no_analysis(*_a: object, **_k: object) -> None:
        raise AssertionError("a cached session was analysed again")

    monkeypatch.setattr(runner, "ProcessPoolExecutor", no_analysis)
    monkeypatch.setattr(runner, "run_session", no_analysis)
    before = {p.name: p.stat().st_mtime_ns for p in (out / "cache").glob("*.json")}
    again = evaluate(manifest, out, Options(workers=2, config_file=videos / "fast.yaml"))
    assert (again.computed, again.cached, again.failed) == (0, 5, 3)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cache").glob("*.json")} == before
    assert _sessions_csv(out)["2"]["rr_bpm"] == rgb["rr_bpm"]


def test_dask_cluster_resume_and_force(
    videos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dask.distributed import LocalCluster

    manifest = _manifest(videos, "dask.csv", _rows(("rgb", "thermal")))
    out = tmp_path / "out"
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        opt = Options(scheduler=cluster.scheduler_address, config_file=videos / "fast.yaml")

        # interrupted after the first session finishes: that one is already persisted
        put = study.Cache.put

        def put_then_stop(self: study.Cache, key: str, result: dict) -> None:
            put(self, key, result)
            raise KeyboardInterrupt

        monkeypatch.setattr(study.Cache, "put", put_then_stop)
        from rrmon.errors import Interrupted  # Ctrl-C says what was kept (issue 17)

        with pytest.raises(Interrupted, match="1 of 2 sessions to run finished and are cached"):
            evaluate(manifest, out, opt)
        monkeypatch.undo()

        resumed = evaluate(manifest, out, opt)
        assert (resumed.computed, resumed.cached, resumed.failed) == (1, 1, 0)
        first = _sessions_csv(out)
        assert {r["modality"] for r in first.values()} == {"rgb", "thermal"}
        assert all(r["worker"] for r in first.values())  # host:pid of the Dask worker

        forced = evaluate(manifest, out, replace(opt, force=True))
        assert (forced.computed, forced.cached) == (2, 0)
        again = _sessions_csv(out)
        assert [again[k]["rr_bpm"] for k in sorted(again)] == [
            first[k]["rr_bpm"] for k in sorted(first)
        ]


def test_cli_prints_the_tables_and_rejects_missing_arguments(videos: Path, tmp_path: Path) -> None:
    app = typer.Typer()
    evaluate_cmd.register(app)
    app.command("noop")(lambda: None)  # keep "evaluate" a sub-command
    bad = CliRunner().invoke(app, ["evaluate"])
    assert bad.exit_code != 0 and "MANIFEST" in str(bad.exception)
    manifest = _manifest(videos, "none.csv", ["gone.mp4,rgb,A,2,standing,indoor-lit,s1,lab"])
    result = CliRunner().invoke(app, ["evaluate", str(manifest), "--out", str(tmp_path)])
    assert isinstance(result.exception, InputError), result.output  # no session analysed
    assert "1 sessions: 0 analysed, 0 from cache, 1 failed" in result.output
    assert "Table 1. Dataset composition" in result.output


def test_evaluate_exits_3_when_no_session_could_be_analysed(
    videos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    from test_faults_input import run_main

    rows = ["gone.mp4,rgb,A,2,standing,indoor-lit,s1,lab", "corrupt.mp4,rgb,A,2,standing,,s1,lab"]
    manifest = _manifest(videos, "allbad.csv", rows)
    out = tmp_path / "o"
    code, stdout, err = run_main(monkeypatch, capsys, "evaluate", str(manifest), "--out", str(out))
    assert code == 3, err
    assert "2 sessions: 1 analysed, 0 from cache, 2 failed" in stdout  # 1 ran, and failed
    assert "none of its 2 sessions could be analysed" in err
    assert (out / "sessions.csv").is_file()  # the error rows are still written
    # one session that works is enough for exit 0
    rows.append(_rows(("rgb",))[0])
    manifest = _manifest(videos, "onegood.csv", rows)
    code, stdout, err = run_main(
        monkeypatch, capsys, "evaluate", str(manifest), "--out", str(out),
        "--config", str(videos / "fast.yaml"),
    )  # fmt: skip
    assert code == 0, err
