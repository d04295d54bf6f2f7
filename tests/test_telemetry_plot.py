"""Figures and the ``rrmon telemetry`` commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from rrmon.commands.telemetry import register
from rrmon.errors import InputError, UsageError
from rrmon.telemetry import Sample, compare_telemetry, plot_telemetry
from rrmon.telemetry.record import COLUMNS, format_row

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _csv(path: Path, power: bool, gpu: bool) -> Path:
    rows = [
        Sample(
            0.5 * (i + 1),
            "pose" if i % 2 else "decode",
            90.0,
            40.0 + i,
            300.0,
            35.0,
            20.0 if gpu else None,
            900.0 if gpu else None,
            22.0 + i if power else None,
            "tegrastats[VDD_IN]" if power else "",
        )
        for i in range(6)
    ]
    lines = [",".join(COLUMNS)] + [",".join(format_row(r)) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def runs(tmp_path: Path) -> dict[str, Path]:
    return {
        "orin": _csv(tmp_path / "orin.csv", power=True, gpu=True),
        "here": _csv(tmp_path / "here.csv", power=False, gpu=False),
    }


def test_plot_and_compare_write_pngs(tmp_path: Path, runs: dict[str, Path]) -> None:
    for csv_path in runs.values():
        png = plot_telemetry(csv_path, tmp_path / "figs" / f"{csv_path.stem}.png")
        assert png.read_bytes()[:8] == PNG_MAGIC
    png = compare_telemetry(list(runs.values()), tmp_path / "cmp.png", ["Orin", "this PC"])
    assert png.read_bytes()[:8] == PNG_MAGIC


def test_compare_label_count_must_match(tmp_path: Path, runs: dict[str, Path]) -> None:
    with pytest.raises(UsageError, match="1 labels given for 2"):
        compare_telemetry(list(runs.values()), tmp_path / "c.png", ["only one"])


def test_empty_csv_is_an_input_error(tmp_path: Path) -> None:
    path = tmp_path / "empty.csv"
    path.write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(InputError, match="no telemetry samples"):
        plot_telemetry(path, tmp_path / "x.png")


@pytest.fixture
def app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """Test root."""

    register(app)
    return app


def test_cli_plot_compare_summary(app: typer.Typer, runs: dict[str, Path], tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["telemetry", "plot", str(runs["orin"])])
    assert result.exit_code == 0, result.output
    assert runs["orin"].with_suffix(".png").read_bytes()[:8] == PNG_MAGIC
    out = tmp_path / "cmp.png"
    args = ["telemetry", "compare", *map(str, runs.values()), "--out", str(out)]
    result = runner.invoke(app, [*args, "--labels", "Orin,here"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == PNG_MAGIC
    result = runner.invoke(app, ["telemetry", "summary", str(runs["here"])])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output)
    assert summary["power"] == "not available" and summary["gpu"] == "not available"
    assert summary["cpu"]["system_mean_percent"] == 42.5


def test_cli_errors_are_ours(app: typer.Typer, tmp_path: Path, runs: dict[str, Path]) -> None:
    result = CliRunner().invoke(app, ["telemetry", "plot", str(tmp_path / "absent.csv")])
    assert isinstance(result.exception, InputError)
    args = ["telemetry", "compare", *map(str, runs.values()), "--labels", "a,b,c"]
    assert isinstance(CliRunner().invoke(app, args).exception, UsageError)


def test_cli_sources_lists_psutil(app: typer.Typer) -> None:
    result = CliRunner().invoke(app, ["telemetry", "sources"])
    assert result.exit_code == 0, result.output
    assert "psutil" in result.output
