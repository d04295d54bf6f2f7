"""Figures like the paper's Fig. platform_perf: (a) power over time, (b) mean utilisation.

Paper §V, "Platform Computational Performance": "(a) total power consumption over time (W);
(b) average CPU, GPU, and memory utilization". A quantity with no source on the platform is
written "not available" where its line or bar would be, never drawn as zero.
Uses matplotlib's object API with the Agg canvas, so no display or pyplot state is needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rrmon.errors import InputError, UsageError
from rrmon.telemetry.record import Sample, read_samples
from rrmon.telemetry.summary import NOT_AVAILABLE, summarize

#: Bars of panel (b): label and the summary entry holding its mean percentage.
_BARS = (
    ("CPU", ("cpu", "system_mean_percent")),
    ("GPU", ("gpu", "mean_percent")),
    ("Memory", ("system_mem", "mean_percent")),
)


def _bar_values(samples: Sequence[Sample]) -> list[float | None]:
    """Mean system CPU, GPU and memory utilisation (%), ``None`` where not available."""
    summary = summarize(samples)
    out: list[float | None] = []
    for _, (group, key) in _BARS:
        entry = summary[group]
        value = entry[key] if isinstance(entry, dict) else NOT_AVAILABLE
        out.append(None if value == NOT_AVAILABLE else float(value))
    return out


def _power_panel(ax: Axes, runs: Sequence[tuple[str, Sequence[Sample]]]) -> None:
    missing = []
    for i, (label, samples) in enumerate(runs):
        points = [(s.time_s, s.power_w) for s in samples if s.power_w is not None]
        if points:
            ax.plot(*zip(*points, strict=True), color=f"C{i}", label=label, linewidth=1.2)
        else:
            missing.append(label)
    if len(missing) == len(runs):
        ax.set_xlim(0, max(max(s.time_s for s in samples) for _, samples in runs))
        ax.set_yticks([])
        ax.text(
            0.5,
            0.5,
            f"power: {NOT_AVAILABLE}",
            ha="center",
            va="center",
            transform=ax.transAxes,
            color="grey",
        )
    elif missing:
        ax.text(
            0.02,
            0.02,
            f"power {NOT_AVAILABLE}: {', '.join(missing)}",
            transform=ax.transAxes,
            fontsize=8,
            color="grey",
        )
    if len(runs) > 1 and len(missing) < len(runs):
        ax.legend(fontsize=8)
    ax.set(xlabel="time (s)", ylabel="total power (W)", title="(a) power over time")
    ax.grid(alpha=0.3)


def _utilisation_panel(ax: Axes, runs: Sequence[tuple[str, Sequence[Sample]]]) -> None:
    width = 0.8 / len(runs)
    for i, (label, samples) in enumerate(runs):
        for j, value in enumerate(_bar_values(samples)):
            x = j - 0.4 + width * (i + 0.5)
            if value is None:
                ax.text(
                    x,
                    2,
                    NOT_AVAILABLE,
                    rotation=90,
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    color="grey",
                )
            else:
                ax.bar(x, value, width * 0.9, color=f"C{i}", label=label if j == 0 else None)
                ax.text(x, value + 1, f"{value:.1f}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(_BARS)), [name for name, _ in _BARS])
    ax.set(ylim=(0, 100), ylabel="mean utilisation (%)", title="(b) average utilisation")
    if len(runs) > 1:
        ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)


def _figure(runs: Sequence[tuple[str, Sequence[Sample]]], png_path: Path, title: str) -> Path:
    fig = Figure(figsize=(10, 4), layout="constrained")
    FigureCanvasAgg(fig)
    ax_power, ax_util = fig.subplots(1, 2)
    _power_panel(ax_power, runs)
    _utilisation_panel(ax_util, runs)
    fig.suptitle(title)
    png_path = Path(png_path)
    try:
        png_path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png_path, dpi=120)
    except OSError as exc:
        raise UsageError(f"cannot write figure {png_path}: {exc.strerror}") from None
    return png_path


def _load(csv_path: Path) -> list[Sample]:
    samples = read_samples(Path(csv_path))
    if not samples:
        raise InputError(f"{csv_path} holds no telemetry samples")
    return samples


def plot_telemetry(csv_path: Path, png_path: Path) -> Path:
    """Draw one run's telemetry CSV as the paper's two-panel figure; returns ``png_path``."""
    samples = _load(csv_path)
    summary = summarize(samples)
    power = summary["power"]
    mean = f"{power['mean_w']:.1f} W mean" if isinstance(power, dict) else f"power {NOT_AVAILABLE}"
    title = f"{Path(csv_path).name}: {summary['wall_s']:.1f} s, {mean}"
    return _figure([(Path(csv_path).stem, samples)], png_path, title)


def compare_telemetry(
    csv_paths: Sequence[Path], png_path: Path, labels: Sequence[str] | None = None
) -> Path:
    """Draw several runs (e.g. one per platform) side by side; returns ``png_path``."""
    if not csv_paths:
        raise UsageError("compare needs at least one telemetry CSV")
    names = list(labels) if labels else [Path(p).stem for p in csv_paths]
    if len(names) != len(csv_paths):
        raise UsageError(f"{len(names)} labels given for {len(csv_paths)} telemetry files")
    runs = [(name, _load(p)) for name, p in zip(names, csv_paths, strict=True)]
    return _figure(runs, png_path, "Platform computational performance")
