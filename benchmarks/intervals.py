"""Calibrated intervals on every rate: the error model fitted on tune, checked on held-out.

    python benchmarks/intervals.py [--fit] [--replicates N] [--no-motion] [--out FILE.md]
                                   [--figure FILE.png] [--analysis KEY]

Issue 31, items 1, 2 and 7. The videos are those of ``benchmarks/heldout.py`` (its grid
of modality × distance × kind per split, domain-randomised, rendered by the working
tree's simulator into the same cache), ``--replicates N`` times over with the split's
next seeds (replicate 0 is exactly heldout.py's grid), and the moving robots of
``benchmarks/motion.py`` (checked, never fitted: they belong to no split). Each is
analysed by the working tree's ``python -m rrmon analyze``; the reports are cached under
a hash of ``src/`` without the simulator and without the error model's coefficients
(``rrmon/profiles/rr_error_model.json``), so refitting does not re-analyse: the
benchmark re-evaluates every interval from the reports' window fields with
``rrmon.breathing.uncertainty``, the functions the analysis itself runs.

Per window: the truth is the mean true rate over the window's breathing seconds
(``accuracy.window_truth``); the error ``|rr_bpm - truth|`` of every accepted window of a
breathing subject is set against its predicted 90 % half-width ``rr_ci_bpm``. ``--fit``
fits the model on the tune split's windows (``fit``: linear quantile regression of the
log half-width on the window's features, a linear programme solved by
``scipy.optimize.linprog``, then one scale per modality that makes the tune split's
coverage 90 %) and writes the coefficients; without it the stored model is checked.
Scored per split and per modality: coverage of the 90 % interval, the median half-width,
the reliability table (predicted half-width bins against the observed error's 90 %
quantile), and the same for the session's rate (against the normal phase's median true
rate, ``expected_rr_bpm``) and the last minute's (against the true breaths of the last 60 s,
a hold counting as no breaths); what the status rule (``ok`` only within the tolerance,
else ``uncertain``) makes of the sessions, before and after; and the reliability diagram
(``--figure``, ``docs/img/reliability.png``: per modality, predicted half-width against
the observed error). ``--analysis KEY`` scores an earlier analysis's cached reports
without analysing, for a change of the interval code or of the status rule alone.
Numbers are measured, never edited by hand.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import linprog

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accuracy import commit_id, window_truth  # noqa: E402
from heldout import (  # noqa: E402
    CACHE,
    CELLS,
    FIRST_SEED,
    REPO,
    RESULTS,
    cell_key,
    file_digest,
    simulator_hash,
)
from heldout import analyse as heldout_analyse  # noqa: E402
from heldout import video_for as heldout_video  # noqa: E402
from motion import cases as motion_cases  # noqa: E402
from motion import video as motion_video  # noqa: E402

from rrmon.breathing import uncertainty as U  # noqa: E402
from rrmon.breathing.aggregate import (  # noqa: E402
    UNSEEN_BPM,
    aggregate_ci,
    phases,
    window_minute_rate,
)
from rrmon.breathing.method import NEIGHBOURS  # noqa: E402
from rrmon.breathing.presence import Event  # noqa: E402
from rrmon.breathing.result import WindowResult  # noqa: E402
from rrmon.simulate.randomize import SPLITS, seeds  # noqa: E402
from rrmon.simulate.scenario import SIMULATOR_VERSION  # noqa: E402

ROOT = Path(__file__).resolve().parent
JOBS = 2
BREATHING = ("protocol", "steady", "lying", "moving")  # kinds whose subject breathes
MODEL = REPO / "src" / "rrmon" / "profiles" / U.MODEL_FILE
# what the intervals are computed by: left out of the reports' cache key, every interval
# is re-evaluated from the reports' other fields
INTERVAL_CODE = (MODEL, REPO / "src" / "rrmon" / "breathing" / "uncertainty.py")


def cells(split: str, replicates: int) -> list[dict]:
    """The split's sessions: heldout.py's grid, ``replicates`` times with fresh seeds."""
    own = seeds(split, len(CELLS) * replicates, FIRST_SEED)
    out = []
    for r in range(replicates):
        for i, (kind, mod, d, pose, breathing, dur) in enumerate(CELLS):
            out.append(dict(split=split, kind=kind, modality=mod, distance_m=float(d), pose=pose,
                            breathing=breathing, duration_s=dur, seed=own[r * len(CELLS) + i],
                            replicate=r))  # fmt: skip
    return out


def analysis_hash() -> str:
    """A hash of what analyses under ``src/``: not the simulator, not the interval code
    (``INTERVAL_CODE``: every interval is re-evaluated from the reports' fields)."""
    h = hashlib.sha1()
    src = REPO / "src"
    sim = src / "rrmon" / "simulate"
    for p in sorted(src.rglob("*")):
        if p.is_relative_to(sim) or p in INTERVAL_CODE:
            continue
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc":
            h.update(str(p.relative_to(src)).encode() + b"\0" + p.read_bytes() + b"\0")
    return "intervals-" + h.hexdigest()[:12]


def interval_hash() -> str:
    """A hash of the interval code (``INTERVAL_CODE``) a report's own intervals came from."""
    h = hashlib.sha1()
    for p in INTERVAL_CODE:
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def motion_cells() -> list[dict]:
    """The moving robots of ``benchmarks/motion.py`` as cells (their own seeds)."""
    out = []
    for case in motion_cases(False):
        out.append(dict(split="moving", kind="moving", case=case, name=case.name,
                        platform=case.platform))  # fmt: skip
    return out


def collect(todo: list[dict], key: str | None = None) -> list[dict]:
    """Render (or reuse) and analyse every cell; each row: cell, truth sidecar, report.
    With ``key``, the reports cached under it, none analysed (a missing one is an error)."""
    where = CACHE / "heldout-videos" / simulator_hash()
    fixed = key is not None
    key = key or analysis_hash()
    print(f"reports cached under {RESULTS / key}", flush=True)
    prepared = []
    for c in todo:
        if c["kind"] == "moving":
            path, doc = motion_video(c["case"], moving=True)
            mod = doc["camera"]["modality"]
            prepared.append(({**c, "modality": mod, "cell": c["name"]}, path, doc))
        else:
            path, doc = heldout_video(c, where)
            prepared.append(({**c, "cell": cell_key(c)}, path, doc))

    def one(item: tuple[dict, Path, dict]) -> dict:
        cell, path, doc = item
        if fixed and not (RESULTS / key / f"{path.stem}-{file_digest(path)}.json").exists():
            raise SystemExit(f"{path.name}: no report cached under {key}")
        report, cached, secs = analyse(key, path, cell)
        side = RESULTS / key / f"{path.stem}-{file_digest(path)}.intervals"
        made_by = side.read_text() if side.exists() else None
        return {"cell": {k: v for k, v in cell.items() if k != "case"}, "video": path.name,
                "truth": doc, "report": report, "cached": cached, "secs": secs,
                "intervals_by": made_by}  # fmt: skip

    with ThreadPoolExecutor(JOBS) as pool:
        rows = list(pool.map(one, prepared))
    for r in rows:
        r["key"] = key
    for r in rows:
        if not r["cached"]:
            rep = r["report"]
            print(f"{r['video']}: {rep.get('status')} {rep.get('rr_bpm')} ({r['secs']:.0f} s)",
                  flush=True)  # fmt: skip
    return rows


def analyse(key: str, video: Path, cell: dict) -> tuple[dict, bool, float]:
    """The working tree's report on ``video`` through its command line (heldout.py's
    ``analyse``), cached under ``key`` with the interval code that made it beside it;
    (report, cached, seconds)."""
    report, cached, took = heldout_analyse(REPO, key, video, cell)
    out = RESULTS / key / f"{video.stem}-{file_digest(video)}.json"
    if not cached and out.exists():
        out.with_suffix(".intervals").write_text(interval_hash())
    return report, cached, took


# -- windows, sessions and minutes with their truth ---------------------------------------


def breathes(row: dict) -> bool:
    """Whether the row's subject breathes (its accepted windows have a true rate)."""
    return row["cell"]["kind"] in BREATHING


def window_rows(row: dict) -> list[dict]:
    """The row's accepted windows, each with its features, its true rate (None where the
    subject does not breathe), its error and the interval its report gave.

    ``previous`` are the rates of the accepted windows before it (the last
    ``NEIGHBOURS``), as ``WindowHistory.rates`` gave them to the analysis."""
    rep = row["report"]
    mod = rep.get("modality") or row["cell"]["modality"]
    out, previous = [], []
    for w in rep.get("windows") or []:
        if not w["accepted"] or w["rr_bpm"] is None:
            continue
        _, true, hold = window_truth(w, row["truth"]) if breathes(row) else (None, None, 0.0)
        out.append({
            "split": row["cell"]["split"], "video": row["video"], "modality": mod,
            "window": w, "x": U.features(w, mod, tuple(previous)), "true": true,
            "hold": hold, "err": None if true is None else abs(w["rr_bpm"] - true),
            "reported_ci": w.get("rr_ci_bpm"),
        })  # fmt: skip
        previous = [*previous, w["rr_bpm"]][-NEIGHBOURS:]
    return out


def minute_truth(truth: dict, t_s: float) -> float | None:
    """The true breaths per minute over ``(t_s - 60, t_s]`` of the recording (a hold's
    seconds count as none; before the recording began, nothing)."""
    rate = truth["truth"]["rate_bpm"]
    seg = rate[max(0, int(round(t_s)) - 60) : int(round(t_s))]
    return float(np.mean(seg)) if seg else None


def rebuilt(row: dict, cis: list[float]) -> tuple[list[WindowResult], list[Event]]:
    """The report's windows and events as the aggregation takes them, each accepted window
    with its re-evaluated interval (``cis``, in order): the report's own numbers, so the
    session's and the minute's intervals come from ``rrmon.breathing.aggregate`` itself."""
    it = iter(cis)
    out = []
    for w in row["report"].get("windows") or []:
        acc = w["accepted"] and w["rr_bpm"] is not None
        out.append(WindowResult(
            w["index"], w["start_s"], w["end_s"], w["accepted"], w["rr_bpm"], w["sqi"],
            w["spectral_flatness"], w["peak_prominence"], w["autocorr"], w["coverage"], "",
            w["reason"] or "", w["fps"], rr_ci_bpm=next(it) if acc else None,
        ))  # fmt: skip
    events = [
        Event(i, e["type"], e["start_s"], e["end_s"], e.get("depth") or 1.0, 1.0)
        for i, e in enumerate(row["report"].get("events") or [])
    ]
    return out, events


def session_rows(row: dict, model: U.ErrorModel) -> dict:
    """The row's session and last-minute rates with the intervals ``model`` gives them
    (the report's windows re-evaluated), their truth and the report's own."""
    rep = row["report"]
    wins = window_rows(row)
    for w in wins:
        w["ci"] = model.half_width(w["x"])
    windows, events = rebuilt(row, [w["ci"] for w in wins])
    rr = rep.get("rr_bpm")
    ci = aggregate_ci(windows, rr, events)
    minute = window_minute_rate(windows, events, windows[-1].end_s) if windows else None
    expected = row["truth"].get("expected_rr_bpm") if breathes(row) else None
    m_true = minute_truth(row["truth"], minute.t_s) if minute and breathes(row) else None
    return {
        "split": row["cell"]["split"], "video": row["video"], "cell": row["cell"]["cell"],
        "modality": rep.get("modality") or row["cell"]["modality"], "kind": row["cell"]["kind"],
        "status": rep.get("status"), "rr": rr, "ci": ci, "true": expected,
        "err": None if rr is None or expected is None else abs(rr - expected),
        "reported_ci": rep.get("rr_ci_bpm"), "accepted": len(wins), "windows": len(windows),
        "minute": None if minute is None else minute.rr_bpm,
        "minute_ci": None if minute is None else minute.rr_ci_bpm,
        "minute_true": m_true,
        "minute_err": None if minute is None or minute.rr_bpm is None or m_true is None
        else abs(minute.rr_bpm - m_true),
        "reported_minute_ci": rep.get("rr_60s_ci_bpm"),
        "win": wins, "rebuilt": (windows, events),
    }  # fmt: skip


# -- the fit --------------------------------------------------------------------------------

OFFSET_BPM = 0.1  # log(|error| + this): a right rate's error is a few hundredths
MIN_BPM = 0.25  # the narrowest interval given: the spectral peak's interpolation
MAX_BPM = 15.0  # the widest: half the band
FOLDS = 5  # cross-validation folds of the tune split (videos kept whole)
MIN_GAIN = 0.01  # a feature joins the model where it lowers the CV loss by 1 % or more


def quantile_fit(
    X: np.ndarray, y: np.ndarray, signs: list[int], tau: float
) -> tuple[float, np.ndarray]:
    """Linear quantile regression of ``y`` on ``X`` at ``tau`` with each coefficient's sign
    bounded (``signs``: +1, -1, or 0 free): the pinball loss as a linear programme
    (intercept, coefficients, positive and negative residuals), solved by HiGHS."""
    n, p = X.shape
    cost = np.r_[np.zeros(1 + p), np.full(n, tau), np.full(n, 1.0 - tau)]
    a_eq = np.hstack([np.ones((n, 1)), X, np.eye(n), -np.eye(n)])
    bounds = [(None, None)]
    bounds += [(0, None) if s > 0 else (None, 0) if s < 0 else (None, None) for s in signs]
    bounds += [(0, None)] * (2 * n)
    res = linprog(cost, A_eq=a_eq, b_eq=y, bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return float(res.x[0]), res.x[1 : 1 + p]


def _design(wins: list[dict], names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    X = np.array([[w["x"][n] for n in names] for w in wins])
    y = np.log(np.array([w["err"] for w in wins]) + OFFSET_BPM)
    return X, y


def _folds(wins: list[dict], folds: int = FOLDS) -> dict[str, int]:
    """Each video's fold (its windows stay together), drawn once from a fixed seed."""
    videos = sorted({w["video"] for w in wins})
    rng = np.random.default_rng(31)
    return dict(zip(videos, (rng.permutation(len(videos)) % folds).tolist(), strict=True))


def out_of_fold(wins: list[dict], names: tuple[str, ...]) -> np.ndarray:
    """The residuals (log scale) of each window under a fit on the other folds."""
    fold = _folds(wins)
    resid = []
    for k in range(FOLDS):
        train = [w for w in wins if fold[w["video"]] != k]
        test = [w for w in wins if fold[w["video"]] == k]
        if not test:
            continue
        Xt, yt = _design(test, names)
        if names:
            X, y = _design(train, names)
            b0, b = quantile_fit(X, y, [U.SIGNS[n] for n in names], U.QUANTILE)
            resid.extend(yt - (b0 + Xt @ b))
        else:
            resid.extend(yt - np.quantile(_design(train, names)[1], U.QUANTILE))
    return np.asarray(resid)


def cv_loss(wins: list[dict], names: tuple[str, ...]) -> float:
    """The mean out-of-fold pinball loss at the 90 % quantile (a proper score of it)."""
    r = out_of_fold(wins, names)
    return float(np.mean(np.where(r > 0, U.QUANTILE * r, (U.QUANTILE - 1.0) * r)))


def select(wins: list[dict]) -> list[tuple[tuple[str, ...], float]]:
    """Forward selection over ``FEATURES`` by ``cv_loss`` on the tune split: add the
    feature that lowers it most, while it lowers it by ``MIN_GAIN`` or more. Returns the
    path, (features, loss) from none on; the last entry is the model's."""
    path = [((), cv_loss(wins, ()))]
    while True:
        chosen = path[-1][0]
        scores = {c: cv_loss(wins, (*chosen, c)) for c in U.FEATURE_NAMES if c not in chosen}
        if not scores:
            return path
        best = min(scores, key=scores.__getitem__)
        if scores[best] > path[-1][1] * (1.0 - MIN_GAIN):
            return path
        path.append(((*chosen, best), scores[best]))


def cross_shift(wins: list[dict], names: tuple[str, ...]) -> float:
    """How far the in-sample 90 % quantile falls short out of sample: the conformal
    quantile of the out-of-fold residuals (cross-conformal calibration on tune alone)."""
    resid = out_of_fold(wins, names)
    n = len(resid)
    level = min(1.0, np.ceil((n + 1) * U.QUANTILE) / n)  # the conformal quantile's rank
    return float(np.quantile(resid, level, method="higher"))


def fit(wins: list[dict], names: tuple[str, ...]) -> U.ErrorModel:
    """The error model fitted on ``wins`` (the tune split's accepted windows of breathing
    subjects): ``log(|error| + OFFSET_BPM)`` at the 90 % quantile (``quantile_fit``), its
    intercept raised by ``cross_shift`` where the fit is optimistic out of sample."""
    X, y = _design(wins, names)
    b0, b = quantile_fit(X, y, [U.SIGNS[n] for n in names], U.QUANTILE)
    shift = max(0.0, cross_shift(wins, names))
    terms = tuple((n, float(c)) for n, c in zip(names, b, strict=True) if abs(c) > 1e-9)
    videos = len({w["video"] for w in wins})
    return U.ErrorModel(
        intercept=float(b0 + shift),
        terms=terms,
        offset_bpm=OFFSET_BPM,
        min_bpm=MIN_BPM,
        max_bpm=MAX_BPM,
        fitted=f"benchmarks/intervals.py --fit: {len(wins)} accepted windows of {videos} "
        f"tune-split videos, simulator v{SIMULATOR_VERSION}; intercept {b0:+.4f} raised "
        f"by {shift:.4f}, the {FOLDS}-fold cross-conformal shift",
    )


# -- the scores -----------------------------------------------------------------------------

BINS = (0.25, 0.5, 1.0, 2.0, 4.0, 15.01)  # predicted half-width bins of the reliability table


def covered(items: list[dict], err: str = "err", ci: str = "ci") -> list[bool]:
    return [x[err] <= x[ci] for x in items if x[err] is not None and x[ci] is not None]


def _cov(sel: list[bool]) -> str:
    return f"{100 * np.mean(sel):.0f} % ({sum(sel)}/{len(sel)})" if sel else "–"


def _q(v: list[float], q: float = 0.5, nd: int = 2) -> str:
    return f"{np.quantile(v, q):.{nd}f}" if v else "–"


def window_table(wins: list[dict]) -> list[str]:
    """Coverage of the windows' 90 % intervals per split and modality."""
    lines = ["| split | modality | windows | covered | median `rr_ci_bpm` | error q90 (BPM) "
             "| `rr_ci_bpm` ≤ 1 |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for split in (*SPLITS, "moving"):
        sel = [w for w in wins if w["split"] == split and w["err"] is not None]
        for mod in ("all", "rgb", "nir", "thermal", "lowlight"):
            m = [w for w in sel if mod == "all" or w["modality"] == mod]
            if not m:
                continue
            narrow = [w["ci"] <= 1.0 for w in m]
            lines.append(
                f"| {split} | {mod} | {len(m)} | {_cov(covered(m))} | "
                f"{_q([w['ci'] for w in m])} | {_q([w['err'] for w in m], 0.9)} | "
                f"{100 * np.mean(narrow):.0f} % |"
            )
    return lines


def reliability(wins: list[dict], by: str = "split") -> list[str]:
    """Predicted half-width against the observed error: per bin, the windows, their mean
    predicted half-width, the observed error's 90 % quantile and the coverage."""
    groups = (*SPLITS, "moving") if by == "split" else ("rgb", "nir", "thermal", "lowlight")
    lines = [f"| {by} | predicted `rr_ci_bpm` | windows | mean predicted | observed error "
             "q90 | covered |", "|---|---|---|---|---|---|"]  # fmt: skip
    for g in groups:
        sel = [w for w in wins if w[by] == g and w["err"] is not None]
        for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
            b = [w for w in sel if lo <= w["ci"] < hi]
            if not b:
                continue
            lines.append(
                f"| {g} | {lo:g}–{min(hi, 15):g} | {len(b)} | {_q([w['ci'] for w in b], 0.5)} | "
                f"{_q([w['err'] for w in b], 0.9)} | {_cov(covered(b))} |"
            )
    return lines


def session_table(sessions: list[dict]) -> list[str]:
    """Coverage of the session's and the last minute's intervals per split."""
    lines = ["| split | sessions with a rate | covered | median `rr_ci_bpm` | minutes with a rate "
             "| covered | median `rr_60s_ci_bpm` |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for split in (*SPLITS, "moving"):
        sel = [s for s in sessions if s["split"] == split]
        ses = [s for s in sel if s["err"] is not None]
        mins = [s for s in sel if s["minute_err"] is not None]
        lines.append(
            f"| {split} | {len(ses)} | {_cov(covered(ses))} | {_q([s['ci'] for s in ses])} "
            f"| {len(mins)} | {_cov(covered(mins, 'minute_err', 'minute_ci'))} "
            f"| {_q([s['minute_ci'] for s in mins])} |"
        )
    return lines


def phase_rows(session: dict, row: dict, tolerance_bpm: float = 2.0) -> list[dict]:
    """The row's phases (``rrmon.breathing.aggregate.phases`` over the session's rebuilt
    windows, with their re-evaluated intervals), each against the mean true rate over its
    breathing seconds; none where the subject does not breathe."""
    if not breathes(row):
        return []
    windows, events = session["rebuilt"]
    rate = row["truth"]["truth"]["rate_bpm"]
    out = []
    for p in phases(windows, events=events, ok_tolerance_bpm=tolerance_bpm):
        seg = [r for r in rate[int(p["start_s"]) : int(np.ceil(p["end_s"]))] if r > 0]
        if not seg or p["rr_bpm"] is None:
            continue
        err = abs(p["rr_bpm"] - float(np.mean(seg)))
        out.append({"split": session["split"], "err": err, "ci": p["rr_ci_bpm"],
                    "ok": p["status"] == "ok", "short": p["windows"] < 4})  # fmt: skip
    return out


def phase_table(rows: list[dict], sessions: list[dict]) -> list[str]:
    """Coverage and status of the phases' intervals per split (``phase_rows``)."""
    lines = ["| split | phases | covered | `ok` | `ok` more than 2 BPM off | of 1–3 windows "
             "(more than 2 BPM off) |", "|---|---|---|---|---|---|"]  # fmt: skip
    every = [p for r, s in zip(rows, sessions, strict=True) for p in phase_rows(s, r)]
    for split in (*SPLITS, "moving"):
        sel = [p for p in every if p["split"] == split and p["ci"] is not None]
        ok = [p for p in sel if p["ok"]]
        short = [p for p in sel if p["short"]]
        lines.append(
            f"| {split} | {len(sel)} | {_cov(covered(sel))} | {len(ok)} | "
            f"{sum(p['err'] > 2.0 for p in ok)} | {len(short)} "
            f"({sum(p['err'] > 2.0 for p in short)}) |"
        )
    return lines


def uncertain_table(sessions: list[dict], tolerances: tuple[float, ...] = (2.0, 3.0)) -> list[str]:
    """Item 3, measured: the sessions with a rate whose subject breathes, ``ok`` before
    (every rate, the rule before item 3) and after (``ok`` only where the session's
    ``rr_ci_bpm`` is within the tolerance: 2 BPM by default, 3 in the DTC profile; the
    rest ``uncertain``), wrong (more than 2 BPM off) and right; the right ones made
    ``uncertain`` split by kind (protocol, or a steady rate)."""
    lines = ["| split | tolerance | rated | wrong `ok` before → after | right `ok` before → after "
             "| `uncertain` | right made `uncertain`: protocol / steady |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for split in (*SPLITS, "moving"):
        rated = [s for s in sessions if s["split"] == split and s["rr"] is not None
                 and s["err"] is not None]  # fmt: skip
        wrong = [s for s in rated if s["err"] > 2.0]
        right = [s for s in rated if s["err"] <= 2.0]
        for tol in tolerances:
            ok = lambda s, t=tol: s["ci"] is not None and s["ci"] <= t  # noqa: E731
            demoted = [s for s in right if not ok(s)]
            protocol = sum(s["kind"] == "protocol" for s in demoted)
            lines.append(
                f"| {split} | {tol:g} BPM | {len(rated)} | {len(wrong)} → "
                f"{sum(map(ok, wrong))} | {len(right)} → {sum(map(ok, right))} | "
                f"{len(rated) - sum(map(ok, rated))} | {protocol} / {len(demoted) - protocol} |"
            )
    return lines


def reliability_figure(wins: list[dict], path: Path) -> Path:
    """The reliability diagram (item 7): per modality, each bin of predicted half-width
    (``BINS``) at its mean predicted half-width against the observed error's 90 %
    quantile, held-out split (filled) and tune (hollow); on the diagonal the interval is
    calibrated, above it too narrow. A bin's marker is sized by its windows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mods = ("rgb", "nir", "thermal", "lowlight")
    fig, axes = plt.subplots(1, len(mods), figsize=(12, 3.4), dpi=110, sharex=True, sharey=True)
    for ax, mod in zip(axes, mods, strict=True):
        for split, fill in (("heldout", True), ("tune", False)):
            sel = [w for w in wins if w["split"] == split and w["modality"] == mod
                   and w["err"] is not None]  # fmt: skip
            pts = []
            for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
                b = [w for w in sel if lo <= w["ci"] < hi]
                if b:
                    q90 = max(float(np.quantile([w["err"] for w in b], 0.9)), 0.02)
                    pts.append((float(np.mean([w["ci"] for w in b])), q90, len(b)))
            if not pts:
                continue
            x, y, n = (np.array(v) for v in zip(*pts, strict=True))
            cov = _cov(covered(sel))
            ax.plot(x, y, color="tab:blue" if fill else "0.5", lw=0.8)
            ax.scatter(x, y, s=12 + 4 * n, color="tab:blue" if fill else "none",
                       edgecolors="tab:blue" if fill else "0.5",
                       label=f"{split}: {len(sel)} windows, covered {cov}")  # fmt: skip
        ax.plot([0.1, 16], [0.1, 16], color="k", lw=0.6, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(0.2, 16)
        ax.set_ylim(0.02, 30)
        ax.set_title(mod, fontsize=9)
        ax.set_xlabel("predicted rr_ci_bpm (BPM)", fontsize=8)
        ax.legend(fontsize=6, loc="upper left")
    axes[0].set_ylabel("observed |error| q90 (BPM)", fontsize=8)
    fig.suptitle("Reliability of the 90 % window intervals (benchmarks/intervals.py)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def consistency(rows: list[dict], sessions: list[dict]) -> str:
    """Whether the reports' own intervals equal the re-evaluated ones, for the reports
    made by the interval code now in the tree (within the reports' rounding: rates and
    intervals to 0.01 BPM)."""
    now = interval_hash()
    mine = {r["video"] for r in rows if r.get("intervals_by") == now}
    checked, off, worst = 0, 0, 0.0
    for s in sessions:
        if s["video"] not in mine:
            continue
        pairs = [(w["reported_ci"], w["ci"]) for w in s["win"]]
        pairs += [(s["reported_ci"], s["ci"]), (s["reported_minute_ci"], s["minute_ci"])]
        for a, b in pairs:
            checked += 1
            if (a is None) != (b is None):
                off += 1
            elif a is not None:
                worst = max(worst, abs(a - b))
                off += abs(a - b) > 0.02
    return (
        f"{checked} intervals of {len(mine)} reports made by this interval code checked against "
        f"their re-evaluation: {off} differ by more than the reports' rounding (largest "
        f"difference {worst:.3f} BPM)"
    )


def non_breathing(rows: list[dict], model: U.ErrorModel) -> str:
    """Accepted windows where nobody breathes (the still person, the empty room)."""
    wins = [w for r in rows if not breathes(r) for w in window_rows(r)]
    cis = [model.half_width(w["x"]) for w in wins]
    if not wins:
        return "No window was accepted where nobody breathes."
    return (
        f"{len(wins)} windows were accepted where nobody breathes (a still person or an empty "
        f"room); their `rr_ci_bpm` median {_q(cis)}, smallest {min(cis):.2f} BPM."
    )


def summarize(rows: list[dict], model: U.ErrorModel, meta: dict, path: list) -> str:
    """The results file; ``path`` the features' forward selection on tune (``select``)."""
    sessions = [session_rows(r, model) for r in rows]
    wins = [w for s in sessions for w in s["win"]]
    coef = ", ".join(f"`{n}` {c:+.3f}" for n, c in model.terms)
    lines = [
        "# Calibrated intervals: the error model on tune, checked on held-out (issue 31)",
        "",
        f"Command: `{meta['command']}`; working tree at `{meta['commit']}` (analysis hash "
        f"`{meta['key']}`, interval code `{interval_hash()}`); simulator v{SIMULATOR_VERSION}; "
        f"{meta['machine']}; {meta['videos']} videos ({meta['fresh']} analysed in this run), "
        f"wall {meta['wall_s']:.0f} s.",
        "",
        "Each accepted window of a breathing subject against the mean true rate over its "
        "breathing seconds; `covered`: the truth within `rr_bpm ± rr_ci_bpm` (target 85–95 %). "
        "Tune: the split the model was fitted on; held-out: the check; moving: the robots of "
        "`benchmarks/motion.py`, never fitted. Every interval is re-evaluated from the "
        "reports' window fields with the stored model.",
        "",
        f"Model (`src/rrmon/profiles/{U.MODEL_FILE}`; {model.fitted}): "
        f"`rr_ci_bpm = clip(exp({model.intercept:+.3f} + Σ coef·feature) - "
        f"{model.offset_bpm:g}, {model.min_bpm:g}, {model.max_bpm:g})`, coefficients {coef}.",
        "",
        "Features chosen by forward selection on the tune split (grouped "
        f"{FOLDS}-fold cross-validated pinball loss at the 90 % quantile, log scale; a feature "
        f"joins where it lowers the loss by {100 * MIN_GAIN:g} % or more): "
        + "; ".join(f"{' + '.join(n) or 'none'} {v:.4f}" for n, v in path)
        + ".",
        "",
        "## Windows",
        "",
        *window_table(wins),
        "",
        "## Reliability: predicted half-width against the observed error",
        "",
        *reliability(wins),
        "",
        "Per modality, held-out split:",
        "",
        *reliability([w for w in wins if w["split"] == "heldout"], by="modality"),
        "",
        "## Sessions and last minutes",
        "",
        "A session's rate against the normal phase's median true rate (`expected_rr_bpm`); the "
        "last minute's (`rr_60s_bpm`) against the true breaths of the recording's last 60 s, a "
        f"hold counting as none (its unmeasured seconds may breathe up to {UNSEEN_BPM:g} BPM "
        "away, `aggregate.UNSEEN_BPM`).",
        "",
        *session_table(sessions),
        "",
        "## Phases",
        "",
        "Each phase (a span of consistent breathing, `phases` in the report) against the mean "
        "true rate over its breathing seconds; `ok` within 2 BPM and over 30 s of windows or "
        "more (two windows' length, `aggregate.CONFIRMING_WINDOWS`; 15 s windows every 5 s: "
        "four windows).",
        "",
        *phase_table(rows, sessions),
        "",
        "## `ok` within tolerance, else `uncertain` (item 3)",
        "",
        "Of the sessions with a rate whose subject breathes: how many the rule before item 3 "
        "(every rate `ok`) and the rule now (`ok` only where `rr_ci_bpm` is within the "
        "tolerance, `rate.ok_tolerance_bpm`: 2 BPM by default, 3 in the DTC profile) call `ok`, "
        "of those more than 2 BPM off (wrong) and within (right).",
        "",
        *uncertain_table(sessions),
        "",
        "## Checks",
        "",
        f"- {consistency(rows, sessions)}.",
        f"- {non_breathing(rows, model)}",
        "",
        "## Sessions",
        "",
        "| split | video | status | rate | `rr_ci_bpm` | truth | minute | `rr_60s_ci_bpm` "
        "| minute truth | windows accepted |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in sessions:
        f = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
        lines.append(
            f"| {s['split']} | {s['video']} | {s['status']} | {f(s['rr'])} | {f(s['ci'])} | "
            f"{f(s['true'])} | {f(s['minute'])} | {f(s['minute_ci'])} | {f(s['minute_true'])} "
            f"| {s['accepted']}/{s['windows']} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit", action="store_true", help=f"fit on tune and write {U.MODEL_FILE}")
    ap.add_argument("--replicates", type=int, default=4, help="grids per split (fresh seeds)")
    ap.add_argument("--no-motion", action="store_true", help="leave out the moving robots")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "intervals.md")
    ap.add_argument("--figure", type=Path, default=REPO / "docs" / "img" / "reliability.png",
                    help="the reliability diagram (PNG)")  # fmt: skip
    ap.add_argument("--analysis", metavar="KEY",
                    help="score the reports cached under KEY (an earlier analysis hash) "
                    "without analysing: for a change of the interval code or of the "
                    "status rule alone, both re-evaluated from the reports")  # fmt: skip
    args = ap.parse_args()
    t0 = time.perf_counter()
    todo = [c for sp in SPLITS for c in cells(sp, args.replicates)]
    todo += [] if args.no_motion else motion_cells()
    rows = collect(todo, args.analysis)
    if args.fit:
        tune = [w for r in rows if r["cell"]["split"] == "tune" for w in window_rows(r)]
        tune = [w for w in tune if w["err"] is not None]
        path = select(tune)
        model = fit(tune, path[-1][0])
        doc = model.to_dict() | {"selection": [[list(n), round(v, 5)] for n, v in path]}
        MODEL.write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {MODEL}")
    stored = json.loads(MODEL.read_text())
    model = U.ErrorModel.from_dict(stored)
    flags = f"{' --fit' * args.fit} --replicates {args.replicates}"
    flags += " --no-motion" * args.no_motion
    flags += f" --analysis {args.analysis}" if args.analysis else ""
    meta = {
        "command": f"python benchmarks/intervals.py{flags}",
        "commit": commit_id(),
        "key": rows[0]["key"] if rows else analysis_hash(),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "videos": len(rows),
        "fresh": sum(not r["cached"] for r in rows),
        "wall_s": time.perf_counter() - t0,
    }
    text = summarize(rows, model, meta, stored.get("selection") or [])
    sessions = [session_rows(r, model) for r in rows]
    figure = reliability_figure([w for s in sessions for w in s["win"]], args.figure)
    print(f"wrote {figure}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    sys.exit(main())
