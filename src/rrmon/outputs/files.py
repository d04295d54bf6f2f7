"""What a run writes, and where (``--out DIR``, ``--json FILE``).

``--out DIR`` holds ``report.json`` (the report contract of ``rrmon.outputs.report``),
``windows.csv`` (one row per window), ``signals.png`` (strongest band-passed signal,
rejected windows shaded red), ``roi.png`` (detection frame with keypoints, chest ROI
and grid) and, with ``--telemetry``, ``telemetry.png``. The files of one run, with
``--json FILE``, are written as one set (``rrmon.outputs.atomic.FileSet``): all or none, and
the previous run's files in DIR are replaced together, never mixed with the new ones.

Privacy: ``roi.png`` is the only image file of a scene rrmon writes (the monitor's
live overlay, ``rrmon.session.live``, is blurred by the same rules). Faces are blurred
unless ``blur=False`` (``--no-blur``): those of every person the pose model found in the
frame. With a fixed ``--roi`` no pose ran on that frame, so the pose model runs on it
now, once, only to find faces; everything outside the ROI is blurred too. Where no pose
model can be loaded, everything but the 64 grid blocks is blurred.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rrmon.config import PoseConfig
from rrmon.errors import Interrupted, OutputError
from rrmon.frames import Box
from rrmon.outputs.atomic import FileSet, write_json
from rrmon.outputs.overlay import roi_label
from rrmon.outputs.report import write_windows_csv
from rrmon.pose import Person
from rrmon.signal.blocks import chest_grid

if TYPE_CHECKING:
    import numpy as np

    from rrmon.session.analysis import Run

log = logging.getLogger(__name__)

OUT_FILES = ("report.json", "windows.csv", "signals.png", "roi.png", "telemetry.png")
"""Every file a run may write into ``--out DIR`` (a previous run's are replaced)."""


def people_for_privacy(rgb: np.ndarray, cfg: PoseConfig) -> list[Person] | None:
    """The people the pose model finds in an image about to be written; None: no model.

    Used only to blur faces in an image on which no pose ran (a fixed ``--roi``).
    """
    try:
        from rrmon.pose.backends import load_pose

        return load_pose(cfg).detect(rgb)
    except Exception as exc:  # any failure to load or run: fall back to blurring more
        log.warning("no pose model for the face blur (%s); blurring all but the blocks", exc)
        return None


def _roi_png_regions(
    run: Run, rgb: np.ndarray, blur: bool
) -> tuple[list[Person], list[Box] | None]:
    """The people whose faces are blurred, and the regions left sharp (None: all)."""
    subject = run.engine.subject
    assert subject is not None
    rec = subject.record
    people = [rec.person] if rec.person else []
    people += [p for p in rec.people if p is not rec.person]
    if not blur or people or subject.roi is None:
        return people, None  # pose ran on this frame: its faces are known
    profile = run.engine.profile
    found = people_for_privacy(rgb, profile.pose)
    if found is not None:
        return found, [subject.roi]
    s = profile.signal
    blocks = chest_grid(subject.roi, rgb.shape[:2], s).boxes()
    return [], blocks


def _labels(report: dict[str, Any]) -> list[tuple[str, Box]]:
    """Every person's chest ROI with their id and rate (``--people all``)."""
    out = []
    for p in report.get("people", []):
        box = p["roi"]["box"]
        if box is None:
            continue
        out.append((roi_label(p["id"], p["rr_bpm"]), tuple(box)))
    return out


def _describe(out_dir: Path | None, json_path: Path | None) -> str:
    where = [str(p) for p in (out_dir, json_path) if p is not None]
    return " and ".join(where)


def write_outputs(
    report: dict[str, Any],
    run: Run,
    out_dir: Path | None = None,
    json_path: Path | None = None,
    blur: bool = True,
    telemetry_csv: Path | None = None,
) -> list[Path]:
    """Write the report and, with ``out_dir``, the CSV and figures; returns the paths.

    Raises ``OutputError`` when a file cannot be written (disk full, folder removed):
    nothing of this run is then in place and the previous files are unchanged. A
    ``--json`` that is a pipe or device is written last (``rrmon.outputs.atomic``): interrupted
    there, ``Interrupted`` names the files already in place.
    """
    if out_dir is None and json_path is None:
        return []
    files = FileSet(out_dir, previous=OUT_FILES)
    try:
        with files:
            _write(files, report, run, out_dir, json_path, blur, telemetry_csv)
    except KeyboardInterrupt:
        if not files.written:
            raise
        # the set was in place; a stream (a pipe nobody reads) was being written
        done = ", ".join(str(p) for p in files.written)
        raise Interrupted(
            f"interrupted while writing {json_path}; already written: {done}"
        ) from None
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise OutputError(
            f"cannot write the results to {_describe(out_dir, json_path)}: {reason}; nothing "
            "of this run was written and the previous files there are unchanged"
        ) from None
    return files.written


def _write(
    files: FileSet,
    report: dict[str, Any],
    run: Run,
    out_dir: Path | None,
    json_path: Path | None,
    blur: bool,
    telemetry_csv: Path | None,
) -> None:
    subject = run.engine.subject
    rec = subject.record if subject is not None else None
    frame = rec.frame_rgb if rec is not None else None
    regions = None
    if out_dir is not None and frame is not None:
        regions = _roi_png_regions(run, frame, blur)
    if json_path is not None:
        write_json(files.beside(json_path), report)
    if out_dir is None:
        return
    # matplotlib only when figures are asked for: a --json run saves its import and memory
    from rrmon.outputs.figures import save_roi_png, save_signals_png
    from rrmon.outputs.overlay import draw_roi

    write_json(files.path("report.json"), report)
    write_windows_csv(files.path("windows.csv"), report)
    title = f"{report['modality']} / {report['platform']} — {Path(report['input']).name}"
    rows, pulse = [], []
    for p in report.get("people", []):
        mine = run.log.for_person(p["id"])
        ci = "" if p.get("rr_ci_bpm") is None else f" ± {p['rr_ci_bpm']:.1f}"
        rate = "no rate" if p["rr_bpm"] is None else f"{p['rr_bpm']:.1f}{ci} BPM ({p['status']})"
        rows.append((f"person {p['id']}: {rate}, {p['triage']}", mine.windows, None, mine.events))
        pulse.append((mine.pulse_windows(p["id"]), p.get("hr_bpm")))
    if not rows:
        subject = run.engine.subject
        pid = subject.track_id if subject is not None else None
        pulse.append((run.log.pulse_windows(pid), report.get("hr_bpm")))
    save_signals_png(
        files.path("signals.png"),
        run.log.windows,
        title,
        report["rr_bpm"],
        run.log.events,
        rows=rows,
        rr_ci_bpm=report.get("rr_ci_bpm"),
        status=report["status"],
        pulse=pulse,
    )
    if rec is not None and frame is not None and regions is not None:
        people, sharp = regions
        s = run.engine.profile.signal
        overlay = draw_roi(
            frame,
            subject.roi,
            rec.person,
            s,
            blur=blur,
            others=people,
            keep=sharp,
            labels=_labels(report),
        )
        save_roi_png(files.path("roi.png"), overlay)
    if telemetry_csv is not None:
        from rrmon.telemetry import plot_telemetry

        plot_telemetry(telemetry_csv, files.path("telemetry.png"))
