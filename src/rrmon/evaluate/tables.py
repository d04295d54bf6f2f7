"""The paper's results tables, computed from evaluated sessions (Markdown and CSV).

1. Dataset composition: sessions per modality/platform × distance (paper Table
   "Dataset Composition Across Modalities, Platforms, and Distances").
2. SQI validity: mean valid-window % per group × distance and the estimated BPM
   (paper Table "Modality-Specific SQI Validity and Estimated RR Across Distances").
3. Operational envelope per modality × distance: ✓ works, • works except the lying pose,
   × fails; poses covered and failure stages (paper Table "Modality-Specific Operational
   Distance and Pose Coverage", §V-B).
4. Protocol check: breath-hold rejection, normal and deep acceptance, RR per phase
   (paper §IV protocol and the multi-panel signal figure).
5. Reference metrics: MAE, RMSE, Pearson r, Bland–Altman bias and 95 % limits, per
   group and overall, for final (session) and window rates.
6. Apnea detection, where the breath-holds are known: sensitivity, onset error and
   false events per hour (beyond the paper; ``rrmon.breathing.presence``).
7. Every person of a scene with several people (``--people all``) against their own
   simulated truth: rate, error, verdict, events and START hint (beyond the paper).
8. Heart rate against its reference, where one is known: coverage, MAE, RMSE, share
   within 5 BPM and the DARPA Triage Challenge's points, for the session's ``hr_bpm`` and
   the ``hr_10s_bpm`` a casualty report carries (beyond the paper).

A session "works" when its report status is ``ok`` (at least one accepted window); a
pose works in a cell when at least half of its sessions there work.
"""

from __future__ import annotations

import statistics
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rrmon.config import Modality
from rrmon.evaluate.manifest import POSES
from rrmon.evaluate.metrics import agreement, dtc_score
from rrmon.evaluate.outcome import MODALITY_LABEL, PLATFORM_LETTER, Outcome
from rrmon.evaluate.reference import PersonTruth
from rrmon.outputs.atomic import atomic_write_text, write_csv
from rrmon.pose.roi import box_iou
from rrmon.pulse.aggregate import DTC_TOLERANCE_BPM

WORKS, WORKS_BUT_LYING, FAILS, EMPTY = "✓", "•", "×", "–"
FAILURE_TEXT = {
    "pose_detection": "pose detection failed",
    "keypoint_alignment": "keypoint alignment failed",
    "sqi": "all windows SQI-rejected",
}
_MODALITY_ORDER = {str(m): i for i, m in enumerate(Modality)}
_PLATFORM_ORDER = {p: i for i, p in enumerate(("spot", "vision60", "husky", "generic"))}


@dataclass(frozen=True)
class Table:
    """A titled table of text cells; ``name`` is its file name without extension."""

    name: str
    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""

    def markdown(self) -> str:
        """A GitHub-flavoured Markdown table with its title (and note) above it."""
        lines = [f"**{self.title}**", ""]
        if self.note:
            lines += [self.note, ""]
        lines.append("| " + " | ".join(self.columns) + " |")
        lines.append("|" + "|".join("---" for _ in self.columns) + "|")
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines) + "\n"

    def write(self, out: Path) -> list[Path]:
        """``<name>.md`` and ``<name>.csv`` in ``out``."""
        md = atomic_write_text(out / f"{self.name}.md", self.markdown())
        rows = [dict(zip(self.columns, r, strict=True)) for r in self.rows]
        return [md, write_csv(out / f"{self.name}.csv", rows, self.columns)]


def _fmt(v: float | None, nd: int = 1) -> str:
    return "" if v is None else f"{v:.{nd}f}"


def _pct(part: int, whole: int) -> str:
    return _fmt(100.0 * part / whole) if whole else ""


def _median(values: Iterable[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def _distances(outcomes: Sequence[Outcome]) -> list[float]:
    return sorted({o.session.distance_m for o in outcomes if o.session.distance_m is not None})


def _dist_label(d: float) -> str:
    return f"{d:g}m"


def _sort_key(o: Outcome) -> tuple[int, int]:
    return (
        _MODALITY_ORDER.get(str(o.session.modality), 99),
        _PLATFORM_ORDER.get(o.session.platform, 99),
    )


def _grouped(
    outcomes: Sequence[Outcome], label: Callable[[Outcome], str]
) -> dict[str, list[Outcome]]:
    """Outcomes by row label, rows in the paper's modality/platform order."""
    groups: dict[str, list[Outcome]] = defaultdict(list)
    for o in sorted(outcomes, key=_sort_key):
        groups[label(o)].append(o)
    return groups


def _modality_row(o: Outcome) -> str:
    return MODALITY_LABEL.get(str(o.session.modality), str(o.session.modality))


def _platforms(group: Sequence[Outcome]) -> str:
    names = dict.fromkeys(
        PLATFORM_LETTER.get(o.session.platform, o.session.platform) for o in group
    )
    return ",".join(names)


def dataset_composition(outcomes: Sequence[Outcome]) -> Table:
    """Table 1: sessions per modality/platform × distance, with totals."""
    dists = _distances(outcomes)
    rows = []
    for mod, group in _grouped(outcomes, _modality_row).items():
        counts = Counter(o.session.distance_m for o in group)
        rows.append(
            (f"{mod} / {_platforms(group)}", *(str(counts[d]) for d in dists), str(len(group)))
        )
    rows.append(("Total sessions", *("" for _ in dists), str(len(outcomes))))
    return Table(
        "table1_dataset",
        "Table 1. Dataset composition across modalities, platforms and distances",
        ("Modality / Platform", *map(_dist_label, dists), "Total"),
        tuple(rows),
    )


def sqi_validity(outcomes: Sequence[Outcome], group_by: tuple[str, ...]) -> Table:
    """Table 2: mean valid-window % per group × distance, and the median estimated BPM."""
    done = [o for o in outcomes if o.analysed]
    dists = _distances(done)
    rows = []
    for label, group in _grouped(done, lambda o: o.group(group_by)).items():
        cells = []
        for d in dists:
            vals = [o.get("valid_window_fraction") for o in group if o.session.distance_m == d]
            cells.append(_fmt(100.0 * statistics.fmean(vals)) if vals else EMPTY)
        rows.append((label, *cells, _fmt(_median(o.get("rr_bpm") for o in group))))
    return Table(
        "table2_sqi_validity",
        "Table 2. SQI validity (valid windows, %) and estimated RR across distances",
        (
            " / ".join(k.replace("_", " ").title() for k in group_by),
            *map(_dist_label, dists),
            "Est. BPM",
        ),
        tuple(rows),
        note="Valid windows: mean share of SQI-accepted windows per session. "
        "Est. BPM: median of the sessions' final rates.",
    )


def _pose_works(group: Sequence[Outcome]) -> dict[str, bool]:
    by_pose: dict[str, list[bool]] = defaultdict(list)
    for o in group:
        by_pose[o.session.pose or "unknown"].append(o.ok)
    return {p: 2 * sum(v) >= len(v) for p, v in by_pose.items()}


def envelope_mark(group: Sequence[Outcome]) -> str:
    """✓, • or × for one modality × distance cell (see the module docstring)."""
    if not group:
        return EMPTY
    works = _pose_works(group)
    if all(works.values()):
        return WORKS
    others = [v for p, v in works.items() if p != "lying"]
    if "lying" in works and not works["lying"] and others and all(others):
        return WORKS_BUT_LYING
    return FAILS


def _failure_text(group: Sequence[Outcome]) -> str:
    failed = [o for o in group if not o.ok]
    if not failed:
        return ""
    stage = Counter(o.get("failure_stage") or o.get("status") or "error" for o in failed)
    top, _ = stage.most_common(1)[0]
    poses = sorted({o.session.pose or "unknown" for o in failed}, key=_pose_rank)
    return f"{'/'.join(poses)}: {FAILURE_TEXT.get(top, top)}"


def _pose_rank(p: str) -> int:
    return POSES.index(p) if p in POSES else len(POSES)


def operational_envelope(outcomes: Sequence[Outcome]) -> Table:
    """Table 3: ✓ / • / × per modality × distance, poses covered, failure stages."""
    done = [o for o in outcomes if o.analysed]
    dists = _distances(done)
    rows = []
    for mod, group in _grouped(done, _modality_row).items():
        marks, failures = [], []
        for d in dists:
            cell = [o for o in group if o.session.distance_m == d]
            marks.append(envelope_mark(cell))
            if text := _failure_text(cell):
                failures.append(f"{_dist_label(d)} {text}")
        covered = sorted({o.session.pose for o in group if o.ok and o.session.pose}, key=_pose_rank)
        rows.append(
            (
                mod,
                _platforms(group),
                *marks,
                ", ".join(p.title() for p in covered) or "none",
                "; ".join(failures),
            )
        )
    return Table(
        "table3_envelope",
        "Table 3. Operational distance and pose coverage",
        ("Modality", "Platform", *map(_dist_label, dists), "Poses", "Failure stage"),
        tuple(rows),
        note=f"{WORKS} works; {WORKS_BUT_LYING} works except the lying pose; {FAILS} fails; "
        f"{EMPTY} no sessions. Poses: those with an RR at some distance.",
    )


PHASES = ("normal", "hold", "deep")


def protocol_check(outcomes: Sequence[Outcome], group_by: tuple[str, ...]) -> Table:
    """Table 4: hold-window rejection, normal/deep acceptance and RR per phase."""
    with_phases = [o for o in outcomes if o.analysed and o.truth.phases]
    groups = dict(_grouped(with_phases, lambda o: o.group(group_by)))
    groups["Overall"] = list(with_phases)
    rows = []
    for label, group in groups.items():
        ws = [w for o in group for w in o.windows]
        by = {p: [w for w in ws if w.phase == p] for p in PHASES}
        acc = {p: sum(w.accepted for w in by[p]) for p in PHASES}
        rr = {p: _median(w.rr_bpm for w in by[p] if w.accepted) for p in PHASES}
        ref = {p: _median(w.reference_rr_bpm for w in by[p]) for p in ("normal", "deep")}
        rows.append(
            (
                label,
                str(len(group)),
                str(len(by["hold"])),
                _pct(len(by["hold"]) - acc["hold"], len(by["hold"])),
                str(len(by["normal"])),
                _pct(acc["normal"], len(by["normal"])),
                str(len(by["deep"])),
                _pct(acc["deep"], len(by["deep"])),
                _fmt(rr["normal"]),
                _fmt(ref["normal"]),
                _fmt(rr["deep"]),
                _fmt(ref["deep"]),
                _fmt(rr["hold"]),
            )
        )
    return Table(
        "table4_protocol",
        "Table 4. Breathing-protocol check (normal 0–30 s, hold 30–50 s, deep 50–70 s)",
        (
            "Group",
            "Sessions",
            "Hold win.",
            "Hold rejected %",
            "Normal win.",
            "Normal accepted %",
            "Deep win.",
            "Deep accepted %",
            "RR normal",
            "Ref normal",
            "RR deep",
            "Ref deep",
            "RR hold",
        ),
        tuple(rows),
        note="A window belongs to a phase when more than half of it lies in that phase. "
        "RR: median of the accepted windows' rates (BPM); Ref: median reference rate.",
    )


def reference_metrics(outcomes: Sequence[Outcome], group_by: tuple[str, ...]) -> Table:
    """Table 5: agreement with the reference per group and overall, session and window."""
    with_ref = [o for o in outcomes if o.analysed and o.reference_rr_bpm is not None]
    groups = dict(_grouped(with_ref, lambda o: o.group(group_by)))
    groups["Overall"] = list(with_ref)
    rows = []
    for label, group in groups.items():
        pairs = {
            "session": [(o.get("rr_bpm"), o.reference_rr_bpm) for o in group],
            "window": [
                (w.rr_bpm, w.reference_rr_bpm)
                for o in group
                for w in o.windows
                if w.accepted and w.rr_bpm is not None and w.reference_rr_bpm is not None
            ],
        }
        for level, pr in pairs.items():
            est = [float("nan") if e is None else e for e, _ in pr]
            a = agreement(est, [r for _, r in pr])
            missing = sum(e is None for e, _ in pr)
            rows.append(
                (
                    label,
                    level,
                    str(a.n),
                    str(missing),
                    _fmt(a.mae, 2),
                    _fmt(a.rmse, 2),
                    _fmt(a.pearson_r, 3),
                    _fmt(a.bias, 2),
                    _fmt(a.loa_low, 2),
                    _fmt(a.loa_high, 2),
                )
            )
    return Table(
        "table5_reference",
        "Table 5. Agreement with the reference rate (BPM)",
        (
            "Group",
            "Level",
            "n",
            "No estimate",
            "MAE",
            "RMSE",
            "Pearson r",
            "Bias",
            "LoA low",
            "LoA high",
        ),
        tuple(rows),
        note="Session: final RR vs the session reference; window: accepted windows vs the "
        "window reference. Bias and 95 % limits of agreement (Bland–Altman): estimate − "
        "reference.",
    )


def _holds(o: Outcome) -> list[tuple[float, float]]:
    return [(a, b) for name, a, b in o.truth.phases if name == "hold"]


def _overlaps(e: dict, a: float, b: float, end_s: float) -> bool:
    stop = e["end_s"] if e["end_s"] is not None else end_s
    return e["start_s"] < b and stop > a


def apnea_detection(outcomes: Sequence[Outcome], group_by: tuple[str, ...]) -> Table:
    """Table 6: apnea events against the known breath-holds (beyond the paper).

    Sensitivity: holds with an apnea event overlapping them; onset error: the first such
    event's start against the hold's; false events: apnea or hypopnea events that overlap
    no hold, per hour of analysed recording.
    """
    with_holds = [o for o in outcomes if o.analysed and o.truth.phases]
    groups = dict(_grouped(with_holds, lambda o: o.group(group_by)))
    groups["Overall"] = list(with_holds)
    rows = []
    for label, group in groups.items():
        holds = found = false = 0
        onset: list[float] = []
        hours = 0.0
        for o in group:
            events = o.get("events") or []
            end = float(o.get("duration_s") or 0.0)
            hours += end / 3600.0
            for a, b in _holds(o):
                holds += 1
                hits = [e for e in events if e["type"] == "apnea" and _overlaps(e, a, b, end)]
                if hits:
                    found += 1
                    onset.append(abs(hits[0]["start_s"] - a))
            false += sum(not any(_overlaps(e, a, b, end) for a, b in _holds(o)) for e in events)
        rows.append(
            (
                label,
                str(len(group)),
                str(holds),
                _pct(found, holds),
                _fmt(statistics.median(onset) if onset else None),
                _fmt(max(onset) if onset else None),
                str(false),
                _fmt(false / hours if hours else None),
            )
        )
    return Table(
        "table6_apnea",
        "Table 6. Apnea detection against the breath-holds (beyond the paper)",
        (
            "Group",
            "Sessions",
            "Holds",
            "Sensitivity %",
            "Onset error median (s)",
            "Onset error max (s)",
            "False events",
            "False events per hour",
        ),
        tuple(rows),
        note="An apnea event counts for a hold when it overlaps it; false events are apnea "
        "or hypopnea events that overlap no hold (rrmon.breathing.presence, the AASM rule).",
    )


MATCH_IOU = 0.3  # a reported person is a simulated one when their boxes overlap this much


def _match(truth: PersonTruth, people: Sequence[dict]) -> dict | None:
    """The reported person whose box overlaps ``truth``'s most (IoU ≥ ``MATCH_IOU``)."""
    scored = [(box_iou(truth.box, p["box"]), p) for p in people if p.get("box")]
    best = max(scored, key=lambda s: s[0], default=(0.0, None))
    return best[1] if best[0] >= MATCH_IOU else None


def per_person(outcomes: Sequence[Outcome]) -> Table:
    """Table 7: each person of a scene with several people against their own truth.

    Needs ``--people all`` in the analysis (``--config`` with ``pose: {people: all}``) and
    the simulator's per-person truth. A simulated person matches the reported person whose
    box overlaps theirs most; one nobody matches is "not found".
    """
    rows = []
    within = scored = 0
    for o in sorted(outcomes, key=lambda o: o.session.line):
        reported = o.get("people") or []
        for t in o.truth.people if o.analysed else ():
            p = _match(t, reported)
            rr = p.get("rr_bpm") if p else None
            err = abs(rr - t.rr_bpm) if rr is not None and t.rr_bpm is not None else None
            if t.rr_bpm is not None and not t.holds:
                scored += 1
                within += err is not None and err <= 1.0
            events = [e["type"] for e in p.get("events", [])] if p else []
            rows.append(
                (
                    o.sid,
                    str(t.id),
                    _fmt(t.distance_m),
                    t.pose or EMPTY,
                    _fmt(t.rr_bpm),
                    "; ".join(f"{a:g}–{b:g} s" for a, b in t.holds) or EMPTY,
                    str(p["id"]) if p else "not found",
                    _fmt(rr),
                    _fmt(err),
                    p.get("breathing", EMPTY) if p else EMPTY,
                    ", ".join(events) or EMPTY,
                    p.get("triage", EMPTY) if p else EMPTY,
                )
            )
    return Table(
        "table7_people",
        "Table 7. Every person in view against their own truth (beyond the paper)",
        (
            "Session",
            "Person",
            "Distance (m)",
            "Pose",
            "True RR",
            "Holds",
            "Reported id",
            "RR",
            "Error",
            "Breathing",
            "Events",
            "Triage hint",
        ),
        tuple(rows),
        note=f"People who breathe throughout: RR within ±1 BPM for {within} of {scored}. "
        f"A reported person matches a simulated one when their boxes overlap (IoU ≥ "
        f"{MATCH_IOU}). The triage hint is START's respiratory criterion, an aid to a trained "
        "responder, not a diagnosis.",
    )


def _hr_pairs(o: Outcome) -> dict[str, tuple[float | None, float | None]]:
    """Table 8's levels: the reported heart rate (None when not measured) and its truth."""
    return {
        "session": (o.measured_hr("hr_bpm"), o.reference_hr_bpm),
        "10 s": (o.measured_hr("hr_10s_bpm"), o.reference_hr_10s_bpm),
    }


def heart_rate(outcomes: Sequence[Outcome], group_by: tuple[str, ...]) -> Table:
    """Table 8: heart rate against the reference, per group and overall (beyond the paper).

    Coverage: sessions whose ``hr_status`` is ``ok`` (``Outcome.measured_hr``); MAE, RMSE
    (``agreement``) and the share within ``DTC_TOLERANCE_BPM`` are of those; DTC points
    (``dtc_score``): +1 within, −1 outside, 0 for a session without a heart rate. The
    session level scores ``hr_bpm`` against the session's true rate, the 10 s level
    ``hr_10s_bpm`` against the true rate of the 10 s before the report's ``hr_end_s``.
    """
    with_ref = [o for o in outcomes if o.analysed and o.reference_hr_bpm is not None]
    groups = dict(_grouped(with_ref, lambda o: o.group(group_by)))
    groups["Overall"] = list(with_ref)
    rows = []
    for label, group in groups.items():
        by_level = [_hr_pairs(o) for o in group]
        for level in ("session", "10 s"):
            pr = [p[level] for p in by_level]
            est = [float("nan") if e is None else e for e, _ in pr]
            ref = [float("nan") if r is None else r for _, r in pr]
            a, score = agreement(est, ref), dtc_score(est, ref)
            rows.append(
                (
                    label,
                    level,
                    str(score.n),
                    str(score.reported),
                    _pct(score.reported, score.n),
                    _fmt(a.mae, 2),
                    _fmt(a.rmse, 2),
                    _pct(score.within, score.reported),
                    str(score.points),
                )
            )
    return Table(
        "table8_heart_rate",
        "Table 8. Heart rate against the reference (BPM; beyond the paper)",
        (
            "Group",
            "Level",
            "Sessions",
            "HR reported",
            "Coverage %",
            "MAE",
            "RMSE",
            f"Within {DTC_TOLERANCE_BPM:g} BPM %",
            "DTC points",
        ),
        tuple(rows),
        note="Coverage: sessions with hr_status ok; MAE, RMSE and within are of those. "
        "Session: hr_bpm vs the session's true rate; 10 s: hr_10s_bpm vs the true rate of "
        "the 10 s before hr_end_s. DTC points (DARPA Triage Challenge): +1 within "
        f"{DTC_TOLERANCE_BPM:g} BPM, −1 outside, 0 when no heart rate is reported.",
    )


def all_tables(outcomes: Sequence[Outcome], group_by: tuple[str, ...]) -> list[Table]:
    """Tables 1–8; tables 4–8 only where phases, references, holds, people or heart-rate
    references exist."""
    tables = [
        dataset_composition(outcomes),
        sqi_validity(outcomes, group_by),
        operational_envelope(outcomes),
    ]
    if any(o.truth.phases for o in outcomes if o.analysed):
        tables.append(protocol_check(outcomes, group_by))
    if any(o.reference_rr_bpm is not None for o in outcomes if o.analysed):
        tables.append(reference_metrics(outcomes, group_by))
    if any(_holds(o) for o in outcomes if o.analysed):
        tables.append(apnea_detection(outcomes, group_by))
    if any(o.truth.people and o.get("people") is not None for o in outcomes if o.analysed):
        tables.append(per_person(outcomes))
    if any(o.reference_hr_bpm is not None for o in outcomes if o.analysed):
        tables.append(heart_rate(outcomes, group_by))
    return tables
