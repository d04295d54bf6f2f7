"""``rrmon evaluate``: a study manifest in, the paper's results tables and figures out.

``rrmon evaluate MANIFEST --out DIR`` runs every session on local worker processes
(``--workers``) or an existing Dask cluster (``--scheduler``); ``--simulate-grid DIR``
first writes the paper's study design with the simulator (``rrmon.evaluate.grid``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console
from rich.markup import escape

from rrmon.commands.options import NumberRange
from rrmon.errors import InputError, Interrupted, OutputError, UsageError
from rrmon.evaluate.manifest import DEFAULT_GROUP_BY

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rrmon.evaluate import Summary
    from rrmon.evaluate.grid import GridSession

console = Console(emoji=False)
err_console = Console(stderr=True, emoji=False)


def _resolution(text: str | None) -> tuple[int, int] | None:
    if not text:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution must look like 480x270, got {text!r}") from None
    return w, h


def _print(summary: Summary, out: Path) -> None:
    console.print(
        f"{summary.sessions} sessions: {summary.computed} analysed, {summary.cached} from "
        f"cache, {summary.failed} failed",
        highlight=False,
    )
    for p in summary.bad_rows:
        console.print(f"[yellow]manifest[/] {escape(str(p))}", highlight=False)
    for sid, msg in summary.errors:
        console.print(f"[yellow]error[/] {escape(f'{sid}: {msg}')}", highlight=False)
    tables = out / "tables.md"
    if tables in summary.files:
        typer.echo(tables.read_text())  # plain: Markdown must not be re-wrapped
    if summary.files:
        console.print(f"wrote {len(summary.files)} files to {escape(str(out))}", highlight=False)


def _check_result(summary: Summary, manifest: Path, out: Path) -> None:
    """Exit 5 when the results could not be written, 3 when no session was analysed."""
    if summary.write_error:
        raise OutputError(summary.write_error)
    if summary.sessions and not summary.succeeded:
        raise InputError(
            f"{manifest}: none of its {summary.sessions} sessions could be analysed "
            f"(the errors are listed above and in {out / 'sessions.csv'})"
        )


def _check_grid_manifest(path: Path, grid: Sequence[GridSession], force: bool) -> None:
    """Refuse to replace a manifest.csv that is not this grid's (a user's own) unasked.

    The same grid in the same folder writes the same manifest (a re-run resumes there).
    """
    from rrmon.evaluate.grid import MANIFEST_FIELDS
    from rrmon.outputs.atomic import csv_text

    if force or not path.is_file():
        return
    wanted = csv_text([s.manifest_row() for s in grid], MANIFEST_FIELDS)
    try:
        same = path.read_text(encoding="utf-8") == wanted
    except (OSError, UnicodeDecodeError):
        same = False
    if not same:
        raise UsageError(
            f"--simulate-grid {path.parent}: {path} exists and is not this grid's manifest; "
            "give another folder, or --force to replace it"
        )


def evaluate_command(
    manifest: Path = typer.Argument(None, help="CSV or YAML manifest, one row per session."),
    out: Path = typer.Option(None, help="Output folder (default: the --simulate-grid DIR)."),
    workers: int = typer.Option(2, min=1, help="Local worker processes."),
    scheduler: str = typer.Option(None, help="Dask scheduler address, e.g. tcp://host:8786."),
    force: bool = typer.Option(
        False,
        "--force",
        help="Recompute cached sessions; with --simulate-grid, replace a different manifest.csv.",
    ),
    config: Path = typer.Option(None, help="YAML file overriding profile settings."),
    pose_model: str = typer.Option(None, "--pose-model", help="Pose weights: path or name."),
    device: str = typer.Option(None, help="Pose device: cpu, cuda, cuda:0 …"),
    group_by: str = typer.Option(
        ",".join(DEFAULT_GROUP_BY), help="Manifest columns that define the table groups."
    ),
    panels: int = typer.Option(9, min=0, help="Sessions in the signal figure."),
    simulate_grid: Path = typer.Option(
        None, "--simulate-grid", help="First simulate the paper's study design into DIR."
    ),
    grid_scale: float = typer.Option(
        1.0,
        min=0.01,
        max=10.0,
        parser=NumberRange(0.01, 10.0),
        help="Multiply the paper's session counts (grid).",
    ),
    duration: float = typer.Option(
        70.0, min=16.0, parser=NumberRange(16.0), help="Seconds per simulated session."
    ),
    resolution: str = typer.Option(None, help="Simulated video size, e.g. 480x270."),
    fps: float = typer.Option(None, help="Simulated frame rate (default: each camera's)."),
) -> None:
    """Evaluate a study: every session through the engine, then the paper's tables."""
    from rrmon.evaluate import Options, evaluate
    from rrmon.outputs.destinations import check_folder

    if simulate_grid is None and manifest is None:
        raise UsageError("give a MANIFEST, or --simulate-grid DIR to simulate the paper's study")
    if simulate_grid is not None and manifest is not None:
        raise UsageError("give either a MANIFEST or --simulate-grid DIR, not both")
    if simulate_grid is not None:
        from rrmon.evaluate.grid import paper_grid, write_grid

        grid = paper_grid(grid_scale, duration, _resolution(resolution), fps)
        check_folder("--simulate-grid", simulate_grid)
        _check_grid_manifest(simulate_grid / "manifest.csv", grid, force)
        if out is not None:
            check_folder("--out", out)
        err_console.print(f"simulating {len(grid)} sessions into {simulate_grid}")
        try:
            manifest = write_grid(simulate_grid, grid, workers, err_console)
        except KeyboardInterrupt:
            raise Interrupted(
                f"interrupted while simulating the study into {simulate_grid}; nothing was "
                "evaluated"
            ) from None
    out = out or simulate_grid
    if out is None:
        raise UsageError("--out DIR is required with a MANIFEST")
    opt = Options(
        config_file=config,
        pose_model=pose_model,
        device=device,
        workers=workers,
        scheduler=scheduler,
        force=force,
        panels=panels,
        group_by=tuple(k.strip() for k in group_by.split(",") if k.strip()),
    )
    summary = evaluate(manifest, out, opt, err_console)
    _print(summary, out)
    _check_result(summary, manifest, out)


def register(app: typer.Typer) -> None:
    """Add ``evaluate`` to the app."""
    app.command("evaluate")(evaluate_command)
