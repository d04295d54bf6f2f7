"""``rrmon evaluate``: a manifest of sessions in, the paper's results section out.

Plan (manifest → requests → cache keys), run what the cache lacks (``runner``), then
write ``sessions.csv``, ``windows.csv``, the tables (``tables``) and figures
(``figures``) into the output folder, as one set (``rrmon.outputs.atomic.FileSet``): a failed
or interrupted write leaves the previous run's files as they were. The outputs are
checked against the manifest and every file it lists before anything runs
(``rrmon.outputs.destinations``). Ctrl-C keeps the sessions finished so far in the cache.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console

from rrmon.breathing.window import WINDOW_FIELDS
from rrmon.errors import Interrupted, RrmonError
from rrmon.evaluate import figures, tables
from rrmon.evaluate.cache import Cache, config_sha256, session_key
from rrmon.evaluate.manifest import DEFAULT_GROUP_BY, RowProblem, Session, load_manifest
from rrmon.evaluate.outcome import Outcome
from rrmon.evaluate.reference import Truth, load_truth
from rrmon.evaluate.runner import Job, Result, run_jobs
from rrmon.outputs.atomic import FileSet, atomic_write_text, write_csv
from rrmon.outputs.destinations import Outputs, check_destinations
from rrmon.session.analysis import Request

TABLE_NAMES = (
    "table1_dataset",
    "table2_sqi_validity",
    "table3_envelope",
    "table4_protocol",
    "table5_reference",
    "table6_apnea",
    "table7_people",
    "table8_heart_rate",
)
RESULT_FILES = (
    "sessions.csv",
    "windows.csv",
    "tables.md",
    *(f"{t}.{ext}" for t in TABLE_NAMES for ext in ("md", "csv")),
    "bland_altman.png",
    "scatter.png",
    "signals.png",
)
"""Every file ``evaluate`` may write into its output folder (besides ``cache/``)."""


@dataclass(frozen=True)
class Options:
    """How to evaluate: the analysis settings shared by every session and the runner's."""

    config_file: Path | None = None
    pose_model: str | None = None
    device: str | None = None
    workers: int = 2
    scheduler: str | None = None
    force: bool = False
    group_by: tuple[str, ...] = DEFAULT_GROUP_BY
    panels: int = 9


@dataclass
class Summary:
    """What a run did: how many sessions, computed, cached, failed; files written."""

    sessions: int = 0
    computed: int = 0
    cached: int = 0
    failed: int = 0
    bad_rows: list[RowProblem] = field(default_factory=list)
    errors: list[tuple[str, str]] = field(default_factory=list)  # (session, message)
    files: list[Path] = field(default_factory=list)
    write_error: str = ""  # why the result files could not be written, if they could not

    @property
    def succeeded(self) -> int:
        """Sessions analysed (whatever their status), from this run or the cache."""
        return self.sessions - self.failed


def _request(s: Session, opt: Options) -> Request:
    return Request(
        inputs={s.modality: str(s.path)},
        modality=str(s.modality),
        platform=s.platform,
        config_file=opt.config_file,
        pose_model=opt.pose_model,
        device=opt.device,
    )


def _ids(sessions: Sequence[Session]) -> list[str]:
    """File stems, made unique with the manifest line where a stem repeats."""
    counts = Counter(s.name for s in sessions)
    return [s.name if counts[s.name] == 1 else f"{s.name}-L{s.line}" for s in sessions]


def _apply(o: Outcome, result: Result) -> Outcome:
    """An outcome with a runner result (report and traces, or the error) filled in."""
    ok = bool(result.get("ok"))
    return Outcome(
        o.session,
        o.sid,
        o.truth,
        o.key,
        report=result["report"] if ok else None,
        error="" if ok else result.get("error", "failed"),
        cached=o.cached,
        worker=result.get("worker", ""),
        traces=result.get("traces", []) if ok else [],
    )


def _plan(
    sessions: Sequence[Session], opt: Options, cache: Cache
) -> tuple[list[Outcome], list[Job]]:
    """Outcomes for every session (cached or failed ones complete) and the jobs to run."""
    config_hashes: dict[tuple[str, str], str] = {}
    outcomes, jobs = [], []
    for s, sid in zip(sessions, _ids(sessions), strict=True):
        req = _request(s, opt)
        try:
            truth = load_truth(s)
        except RrmonError as exc:
            outcomes.append(Outcome(s, sid, Truth(), error=f"reference: {exc}"))
            continue
        if not s.path.exists():
            outcomes.append(Outcome(s, sid, truth, error=f"{s.path}: no such file"))
            continue
        cfg = (s.platform, str(s.modality))
        if cfg not in config_hashes:
            config_hashes[cfg] = config_sha256(req)  # a bad --config stops the run here
        key = session_key(cache.content_hash(s.path), config_hashes[cfg])
        out = Outcome(s, sid, truth, key)
        hit = None if opt.force else cache.get(key)
        if hit is not None:
            out.cached = True
            out = _apply(out, hit)
        elif all(j.key != key for j in jobs):  # the same input listed twice runs once
            jobs.append(Job(key, req, sid))
        outcomes.append(out)
    cache.save_hashes()
    return outcomes, jobs


def _bad_row(p: RowProblem) -> dict[str, Any]:
    return {
        "session": "",
        "line": p.line,
        "path": p.path,
        "state": "error",
        "error": f"manifest line {p.line}: {p.message}",
    }


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(k for r in rows for k in r))


def write_outputs(
    out: Path, outcomes: Sequence[Outcome], bad_rows: Sequence[RowProblem], opt: Options
) -> list[Path]:
    """``sessions.csv``, ``windows.csv``, tables 1–5 (Markdown + CSV), figures, as a set."""
    with FileSet(out, previous=RESULT_FILES) as files:
        _write_results(files, outcomes, bad_rows, opt)
    return files.written


def _write_results(
    files: FileSet, outcomes: Sequence[Outcome], bad_rows: Sequence[RowProblem], opt: Options
) -> None:
    rows = [o.row() for o in sorted(outcomes, key=lambda o: o.session.line)]
    rows += [_bad_row(p) for p in bad_rows]
    rows.sort(key=lambda r: r["line"])
    write_csv(files.path("sessions.csv"), rows, _columns(rows))
    wrows = [w for o in outcomes for w in o.window_rows()]
    wcols = [
        "session",
        "line",
        "modality",
        "platform",
        "distance_m",
        "pose",
        *WINDOW_FIELDS,
        "phase",
        "reference_rr_bpm",
    ]
    write_csv(files.path("windows.csv"), wrows, wcols)
    made = tables.all_tables(outcomes, opt.group_by)
    for t in made:
        assert t.name in TABLE_NAMES, t.name
        t.write(files.staging([f"{t.name}.md", f"{t.name}.csv"]))
    atomic_write_text(files.path("tables.md"), "\n".join(t.markdown() for t in made))
    if any(t.name == "table5_reference" for t in made):
        figures.bland_altman_png(files.path("bland_altman.png"), outcomes, opt.group_by)
        figures.scatter_png(files.path("scatter.png"), outcomes, opt.group_by)
    chosen = figures.choose_panels(outcomes, opt.panels)
    if chosen:
        figures.signals_png(files.path("signals.png"), chosen)


def inputs_of(manifest: Path, sessions: Sequence[Session], opt: Options) -> list[Path | str | None]:
    """Every file an evaluation reads: the manifest, each session and belt file, --config."""
    paths: list[Path | str | None] = [manifest, opt.config_file, opt.pose_model]
    for s in sessions:
        paths += [s.path, s.reference_signal, s.path.with_suffix(".json")]
    return paths


def evaluate(
    manifest: Path, out: Path, opt: Options | None = None, console: Console | None = None
) -> Summary:
    """Evaluate every session of ``manifest`` into ``out`` (see the module docstring)."""
    opt = opt or Options()
    sessions, bad_rows = load_manifest(manifest)
    outputs = Outputs(folders={"--out": (out, (*RESULT_FILES, "cache"))}, keep=frozenset({"cache"}))
    for notice in check_destinations(inputs_of(manifest, sessions, opt), outputs):
        if console is not None:
            console.print(f"[yellow]warning:[/] {notice} (finished sessions come from its cache)")
    out.mkdir(parents=True, exist_ok=True)
    cache = Cache(out)
    outcomes, jobs = _plan(sessions, opt, cache)
    by_key: dict[str, list[int]] = {}
    for i, o in enumerate(outcomes):
        if o.key and not o.cached:
            by_key.setdefault(o.key, []).append(i)

    def finished(job: Job, result: Result) -> None:
        if not result.get("transient"):
            cache.put(job.key, result)  # persisted now: an interrupted run resumes here
        for i in by_key[job.key]:
            outcomes[i] = _apply(outcomes[i], result)

    started_ns = time.time_ns() - 10_000_000  # file times are coarser than the clock
    try:
        run_jobs(
            jobs,
            finished,
            workers=opt.workers,
            scheduler=opt.scheduler,
            cached=sum(o.cached for o in outcomes),
            console=console,
        )
    except KeyboardInterrupt:
        done = sum(cache.stored_since(j.key, started_ns) for j in jobs)
        if not done:
            kept = f"none of the {len(jobs)} sessions to run had finished"
        else:
            kept = (
                f"{done} of {len(jobs)} sessions to run finished and are cached in "
                f"{cache.root} (the same command resumes there)"
            )
        raise Interrupted(f"interrupted; {kept}; no tables written") from None
    summary = Summary(
        sessions=len(sessions) + len(bad_rows),
        computed=len(jobs),
        cached=sum(o.cached for o in outcomes),
        failed=sum(bool(o.error) for o in outcomes) + len(bad_rows),
        bad_rows=list(bad_rows),
        errors=[(o.sid, o.error) for o in outcomes if o.error],
    )
    try:
        summary.files = write_outputs(out, outcomes, bad_rows, opt)
    except OSError as exc:
        summary.write_error = (
            f"cannot write the results to {out}: {exc.strerror or exc}; nothing of this run "
            f"was written there (the sessions are cached in {cache.root})"
        )
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted while writing the tables; the previous ones in {out} are unchanged "
            f"and every session is cached in {cache.root}"
        ) from None
    return summary
