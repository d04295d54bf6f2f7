"""Pinned releases and the working tree side by side, on a tuning and a held-out split.

    python benchmarks/heldout.py [--split tune|heldout|both] [--quick] [--out FILE.md]

Issue 21, item 5. One small grid of simulated videos per split (640×360, 10 fps; the
paper's 70 s protocol over modality × distance × pose, steady rates 8–32 BPM, a still
person, an empty room, lying subjects), rendered by the working tree's simulator with
the domain randomisation of ``rrmon.simulate.randomize`` (subject, garment, room,
compression, noise, defocus, light drawn from the seed; the tune and held-out seeds
share no subject, room or garment) and cached in ``benchmarks/.cache/heldout-videos/
<hash of src/rrmon/simulate>``. Each video is analysed by every pinned
release (``RELEASES``, materialised as detached git worktrees under
``benchmarks/.cache/releases/<sha>``) and by the working tree, each through its own
command line (``python -m rrmon analyze VIDEO --json OUT --modality M --platform P``
with ``PYTHONPATH=<tree>/src``), two at a time. A result is cached under a hash of the tree's
``src/`` without the simulator (so a working tree whose analysis equals a release's
shares its results) and the video's digest; a rerun only analyses what changed.

Scored as the maintainers' held-out table of issue 21, per split and per cell
(modality × distance × kind), with the window and event scores of
``benchmarks/accuracy.py``. Thresholds are to be chosen on ``tune``; ``heldout`` is
what is reported.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accuracy import (  # noqa: E402  (a sibling script, not a package)
    ENV,
    PLATFORM,
    _fmt,
    _pct,
    commit_id,
    event_scores,
    holds_of,
    window_scores,
    window_truth,
)

from rrmon.config import Modality  # noqa: E402
from rrmon.simulate.cameras import Camera  # noqa: E402
from rrmon.simulate.randomize import SPLITS, Variation, draw, seeds, split_of  # noqa: E402
from rrmon.simulate.scenario import SIMULATOR_VERSION  # noqa: E402

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent
CACHE = ROOT / ".cache"
RESULTS = CACHE / "heldout-results"
RELEASES_DIR = CACHE / "releases"
PYTHON = Path(sys.executable)  # the venv that runs the benchmark runs every tree
# The pinned releases, oldest first: f53eccf did best on the maintainers' held-out set
# (issue 21), f7dbf97 is the release issue 21 measured, 8312c14 the last one landed.
RELEASES = ("f53eccf", "f7dbf97", "8312c14")
WORKING = "working tree"
FIRST_SEED = 21_000  # each split takes its seeds (randomize.split_of) from here on
JOBS = 2
RESOLUTION, FPS = (640, 360), 10.0
TIMEOUT_S = 1800.0
BREATHING_KINDS = ("protocol", "steady")
# (kind, modality, distance m, pose, breathing, duration s); the seed comes from the split.
CELLS = (
    *(("protocol", "rgb", d, p, "paper", 70.0) for d, p in ((2, "standing"), (4, "seated"),
                                                            (6, "standing"), (8, "seated"))),
    *(("protocol", "nir", d, p, "paper", 70.0) for d, p in ((2, "seated"), (4, "standing"),
                                                            (6, "seated"), (8, "standing"))),
    *(("protocol", "thermal", d, p, "paper", 70.0) for d, p in ((2, "standing"), (4, "seated"),
                                                                (6, "standing"))),
    *(("protocol", "lowlight", d, p, "paper", 70.0) for d, p in ((2, "seated"), (4, "standing"),
                                                                 (6, "seated"))),
    ("steady", "rgb", 3, "seated", "steady:8", 45.0),
    ("steady", "rgb", 4, "standing", "steady:20", 45.0),
    ("steady", "rgb", 3, "seated", "steady:32", 45.0),
    ("steady", "nir", 4, "seated", "steady:16", 45.0),
    ("steady", "thermal", 4, "standing", "steady:12", 45.0),
    ("still", "rgb", 3, "seated", "steady:15+hold:1-59", 60.0),
    ("empty", "rgb", 0, "", "", 40.0),
    ("lying", "rgb", 3, "lying", "steady:18", 45.0),
    ("lying", "thermal", 3, "lying", "steady:14", 45.0),
)  # fmt: skip
# --quick: 12 of them (indices into CELLS), every kind and modality at least once.
QUICK = (0, 1, 2, 5, 9, 12, 15, 16, 18, 19, 20, 21)


def grid(split: str, quick: bool = False) -> list[dict]:
    """The split's sessions, each a dict of scenario fields plus ``kind`` and ``split``."""
    out = []
    own = seeds(split, len(CELLS), FIRST_SEED)
    for i in QUICK if quick else range(len(CELLS)):
        kind, mod, d, pose, breathing, dur = CELLS[i]
        seed = own[i]
        out.append(dict(split=split, kind=kind, modality=mod, distance_m=float(d), pose=pose,
                        breathing=breathing, duration_s=dur, seed=seed))  # fmt: skip
    return out


def cell_key(cell: dict) -> str:
    """The cell a video belongs to: modality × distance × kind."""
    if cell["kind"] == "empty":
        return "empty"
    return f"{cell['modality']} {cell['distance_m']:g} m {cell['kind']}"


def video_name(cell: dict) -> str:
    if cell["kind"] == "empty":
        return f"{cell['split']}_empty_s{cell['seed']}.mp4"
    br = cell["breathing"].replace(":", "").replace("+", "_")
    return (
        f"{cell['split']}_{cell['modality']}_{cell['distance_m']:g}m_{cell['pose']}_{br}"
        f"_s{cell['seed']}.mp4"
    )


def video_for(cell: dict, videos: Path) -> tuple[Path, dict]:
    """Render (or reuse) the cell's video in ``videos`` with the working tree's simulator,
    randomised from its seed."""
    from rrmon.simulate import Scenario, simulate

    assert split_of(cell["seed"]) == cell["split"]
    path = videos / video_name(cell)
    side = path.with_suffix(".json")
    if not side.exists():
        videos.mkdir(parents=True, exist_ok=True)
        person, variation = draw(cell["seed"])
        if cell["kind"] == "empty":
            return path, empty_room(path, cell, variation)
        mod = cell["modality"]
        simulate(
            Scenario(
                modality=Modality(mod),
                environment=ENV[mod],
                resolution=RESOLUTION if mod != "thermal" else None,
                fps=FPS,
                distance_m=cell["distance_m"],
                pose=cell["pose"],
                breathing=cell["breathing"],
                duration_s=cell["duration_s"],
                seed=cell["seed"],
                person=person,
                variation=variation,
            ),
            path,
        )
    return path, json.loads(side.read_text())


def room_frames(
    cell: dict,
    var: Variation,
    distance_m: float = 3.0,
    pitch_rad: float = -0.05,
    resolution: tuple[int, int] | None = RESOLUTION,
) -> tuple[Camera, Iterator[np.ndarray]]:
    """The camera and the I420 frames of the cell's room with nobody in it, through the
    same sensor, optics, shake and encoder settings as the other videos (the simulator
    needs a subject, so assembled here); ``distance_m`` and ``pitch_rad`` place the wall
    as a subject's video at that distance would (``benchmarks/departure.py``)."""
    from rrmon.simulate.background import ROOMS, render_background
    from rrmon.simulate.cameras import camera_for
    from rrmon.simulate.motion import exposed_shake
    from rrmon.simulate.render import Renderer
    from rrmon.simulate.sensors import ENVIRONMENTS, light_track, sensor_layers

    mod, seed = Modality(cell["modality"]), cell["seed"]
    cam = camera_for(mod).with_output(resolution, FPS)
    env = ENVIRONMENTS[ENV[mod.value]]
    room = ROOMS[var.room] if var.room else None
    back = render_background(cam, distance_m, pitch_rad, env.outdoor, env.daylight, seed, room)
    layers = var.layers(sensor_layers(cam, [], back, env, seed), cam, seed)
    times = np.arange(int(cell["duration_s"] * FPS)) / FPS
    gain, noise, exposure = light_track(cam, env, times, None, distance_m, layers.gain)
    shake = exposed_shake(times, exposure, cam.focal_px, cam.quadruped, seed)
    renderer = Renderer(cam, [], layers, seed, [])
    frames = (
        renderer.render([], [], shake[i], float(gain[i]), float(noise[i]))
        for i in range(times.size)
    )
    return cam, frames


def empty_room(path: Path, cell: dict, var: Variation) -> dict:
    """The split's room with nobody in it (``room_frames``), written as the cell's video."""
    from rrmon.simulate.encode import CRF, H264Writer

    cam, frames = room_frames(cell, var)
    tmp = path.with_suffix(".part.mp4")
    with H264Writer(tmp, cam.width, cam.height, FPS, crf=var.crf or CRF) as writer:
        for frame in frames:
            writer.write(frame)
    tmp.replace(path)
    truth = {"truth": {"expected_rr_bpm": None, "phase": [], "rate_bpm": []}}
    path.with_suffix(".json").write_text(json.dumps({**truth, "variation": asdict(var)}))
    return truth


def _git(*args: str) -> str:
    done = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"git {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout.strip()


def release_tree(pin: str) -> Path:
    """The pinned commit as a detached worktree under ``.cache/releases/<sha>``."""
    sha = _git("rev-parse", "--verify", f"{pin}^{{commit}}")
    tree = RELEASES_DIR / sha
    if not (tree / "src" / "rrmon").is_dir():
        RELEASES_DIR.mkdir(parents=True, exist_ok=True)
        _git("worktree", "prune")
        _git("worktree", "add", "--detach", str(tree), sha)
    return tree


def src_hash(tree: Path) -> str:
    """A hash of the files under ``tree/src`` that analyse (reports are cached by it):
    all but the simulator's, which renders the videos and never analyses them."""
    h = hashlib.sha1()
    src = tree / "src"
    sim = src / "rrmon" / "simulate"
    for p in sorted(src.rglob("*")):
        if p.is_relative_to(sim):
            continue
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc":
            h.update(str(p.relative_to(src)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:12]


def simulator_hash() -> str:
    """A hash of the simulator's sources (videos are cached by it) and of this grid."""
    h = hashlib.sha1(repr((CELLS, FIRST_SEED, RESOLUTION, FPS)).encode())
    for p in sorted((REPO / "src" / "rrmon" / "simulate").glob("*.py")):
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def file_digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()[:12]


def analyse(tree: Path, key: str, video: Path, cell: dict) -> tuple[dict, bool, float]:
    """The tree's report on ``video`` through its command line, with the cell's
    ``platform`` (default: its modality's, ``PLATFORM``); (report, cached, seconds)."""
    out = RESULTS / key / f"{video.stem}-{file_digest(video)}.json"
    if out.exists():
        return json.loads(out.read_text()), True, 0.0
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".part.json")
    mod = cell["modality"]
    env = {**os.environ, "PYTHONPATH": str(tree / "src"), "OMP_NUM_THREADS": "1"}
    cmd = [str(PYTHON), "-m", "rrmon", "analyze", str(video), "--json", str(tmp),
           "--modality", mod, "--platform", cell.get("platform") or PLATFORM[mod],
           "--quiet"]  # fmt: skip
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S)
    took = time.perf_counter() - t0
    if not tmp.exists():
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        return {"status": f"error (exit {done.returncode}): {tail[0]}"}, False, took
    tmp.replace(out)
    return json.loads(out.read_text()), False, took


def normalised(report: dict) -> dict:
    """The report fields the scorer reads; what an older release lacks takes its default."""
    return {
        "status": report.get("status"),
        "rr_bpm": report.get("rr_bpm"),
        "breathing": report.get("breathing"),
        "events": report.get("events") or [],
        "valid_window_fraction": report.get("valid_window_fraction") or 0.0,
        "windows": [dict(w) for w in report.get("windows") or []],
    }


def make_row(cell: dict, path: Path, truth: dict, reports: dict[str, dict]) -> dict:
    """A row as ``accuracy.py`` scores it: the cell, its truth and each tree's result."""
    t = truth["truth"]
    expected = t["expected_rr_bpm"] if cell["kind"] not in ("still", "empty") else None
    row = {**cell, "video": path.name, "cell": cell_key(cell), "expected": expected}
    row["holds"] = holds_of(truth) if t["phase"] else []
    row["look"] = look(truth)
    row["results"] = {}
    for name, report in reports.items():
        res = normalised(report)
        for w in res["windows"]:
            w["phase"], w["true_bpm"], w["hold_share"] = window_truth(w, truth)
        row["results"][name] = res
    return row


def look(truth: dict) -> str:
    """The randomised look of a video, from its sidecar: subject, garment, room, CRF,
    noise scale, defocus and light."""
    scenario = truth.get("scenario") or {}
    v = scenario.get("variation") or truth.get("variation")
    if not v:
        return "default"
    light = f"{v['lighting']} {v['light_strength']:g}" if v["lighting"] != "even" else "even"
    who = scenario.get("person") or "nobody"
    return (f"{who}, {v['garment']}, {v['room']}, CRF {v['crf']}, noise ×{v['noise_scale']:g}, "
            f"defocus {v['defocus_px']:g} px, {light}")  # fmt: skip


def _breathing(r: dict) -> bool:
    return r["kind"] in BREATHING_KINDS


def scores(rows: list[dict], name: str) -> dict:
    """Issue 21's held-out table for tree ``name`` over ``rows``.

    Breathing videos are the protocol and steady ones (lying subjects are scored on
    their own); "within 2 BPM" counts over all of them, a video without a rate counting
    as a miss; the MAE is over the videos with a rate. Windows are those of the
    breathing videos, labelled by ``accuracy.window_truth``.
    """
    breathing = [r for r in rows if _breathing(r)]
    rates = [(r["results"][name]["rr_bpm"], r["expected"]) for r in breathing]
    errs = [abs(v - e) for v, e in rates if v is not None]
    win = window_scores(rows, name, _breathing)
    ev = event_scores([r for r in rows if r["kind"] == "protocol"], name)
    absent = [r["cell"] for r in rows if r["kind"] in (*BREATHING_KINDS, "lying")
              and r["results"][name]["breathing"] == "absent"]  # fmt: skip
    lying = [r for r in rows if r["kind"] == "lying"]
    return {
        "n_breathing": len(breathing),
        "with_rate": len(errs),
        "within_2": sum(e <= 2.0 for e in errs),
        "mae": float(np.mean(errs)) if errs else None,
        "normal": win["normal"],
        "normal_right": win["normal_right"],
        "wrong": win["wrong"],
        "n_acc": win["n_acc"],
        "hold_major": win["hold_major"],
        "hold_whole": win["hold_whole"],
        "window_mae": win["mae"],
        "absent": absent,
        "holds": ev["holds"],
        "holds_found": ev["found"],
        "onset": ev["onset"],
        "false_events": ev["false"],
        "still": [_still_ok(r["results"][name]) for r in rows if r["kind"] == "still"],
        "empty": [
            r["results"][name]["status"] == "no_person" for r in rows if r["kind"] == "empty"
        ],
        "lying_found": sum(r["results"][name]["status"] != "no_person" for r in lying),
        "lying_within_1": sum(
            r["results"][name]["rr_bpm"] is not None
            and abs(r["results"][name]["rr_bpm"] - r["expected"]) <= 1.0
            for r in lying
        ),
        "n_lying": len(lying),
    }


def _still_ok(res: dict) -> bool:
    """The still person: no rate, and not called breathing."""
    return res["rr_bpm"] is None and res["breathing"] in (None, "absent", "unknown")


def cell_scores(rows: list[dict], name: str) -> dict[str, dict]:
    """Per cell: final-RR error (mean over its videos; ``None`` without a rate), normal
    windows accepted, hold windows (> ½ inside) rejected, verdicts, main rejection."""
    out: dict[str, dict] = {}
    for key in dict.fromkeys(r["cell"] for r in rows):
        sel = [r for r in rows if r["cell"] == key]
        res = [r["results"][name] for r in sel]
        errs = [abs(x["rr_bpm"] - r["expected"]) for x, r in zip(res, sel, strict=True)
                if x["rr_bpm"] is not None and r["expected"] is not None]  # fmt: skip
        win = window_scores(sel, name, lambda r: True)
        reasons = [w["reason"] for x in res for w in x["windows"]
                   if w["phase"] == "normal" and not w["accepted"] and w.get("reason")]  # fmt: skip
        out[key] = {
            "rr": [x["rr_bpm"] for x in res],
            "err": float(np.mean(errs)) if errs else None,
            "normal": win["normal"],
            "hold": win["hold_major"],
            "breathing": sorted({x["breathing"] or "–" for x in res}),
            "status": sorted({str(x["status"]) for x in res}),
            # the most common; a tie goes to the first in name order (a set's order is
            # the string hash's, which changes from run to run)
            "reason": max(sorted(set(reasons)), key=reasons.count) if reasons else None,
            "expected": [r["expected"] for r in sel],
        }
    return out


def _frac(sel: list[bool]) -> float | None:
    return float(np.mean(sel)) if sel else None


def _ratio(sel: list[bool]) -> str:
    return f"{sum(sel)}/{len(sel)}" if sel else "–"


def _table(names: list[str], rows: list[tuple[str, Callable[[dict], str]]], s: dict) -> list[str]:
    lines = ["| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for label, f in rows:
        lines.append(f"| {label} | " + " | ".join(f(s[n]) for n in names) + " |")
    return lines


SUMMARY_ROWS: tuple[tuple[str, Callable[[dict], str]], ...] = (
    ("breathing videos with a rate", lambda s: f"{s['with_rate']} / {s['n_breathing']}"),
    ("final RR within 2 BPM (of all breathing videos)",
     lambda s: f"{100 * s['within_2'] / s['n_breathing']:.0f} % ({s['within_2']})"
     if s["n_breathing"] else "–"),
    ("final RR MAE (videos with a rate)", lambda s: _fmt(s["mae"])),
    ("normal-phase windows accepted", lambda s: _pct(s["normal"])),
    ("normal-phase windows with a rate within 2 BPM", lambda s: _pct(s["normal_right"])),
    ("accepted breathing windows more than 2 BPM off", lambda s: f"{s['wrong']} of {s['n_acc']}"),
    ("windows more than half inside the hold rejected", lambda s: _pct(s["hold_major"])),
    ("windows wholly inside the hold rejected", lambda s: _pct(s["hold_whole"])),
    ("per-window MAE, accepted breathing windows", lambda s: _fmt(s["window_mae"])),
    ("breathing people reported `breathing: absent`",
     lambda s: f"{len(s['absent'])}" + (f" ({', '.join(s['absent'])})" if s["absent"] else "")),
    ("apnea event for a protocol hold (onset error median / max, s)",
     lambda s: f"{s['holds_found']} of {s['holds']}" + (
         f" ({np.median(s['onset']):.1f} / {np.max(s['onset']):.1f})" if s["onset"] else "")),
    ("apnea events outside any hold (protocol)", lambda s: str(s["false_events"])),
    ("still person: no rate, `absent`/`unknown`", lambda s: _ratio(s["still"])),
    ("empty room: `no_person`", lambda s: _ratio(s["empty"])),
    ("lying subjects found / RR within 1 BPM",
     lambda s: f"{s['lying_found']} / {s['lying_within_1']} of {s['n_lying']}"),
)  # fmt: skip


def _cell_text(c: dict) -> str:
    rr = " ".join(_fmt(v, 1) for v in c["rr"])
    verdict = "/".join(c["breathing"])
    hold = f", hold {_ratio(c['hold'])}" if c["hold"] else ""
    why = f", {c['reason']}" if c["reason"] else ""
    return f"{rr} · {_ratio(c['normal'])}{hold} · {verdict}{why}"


def _delta(new: dict, old: dict) -> str:
    """Working tree minus a release in one cell: final-RR error and normal acceptance."""
    parts = []
    had, has = sum(v is not None for v in old["rr"]), sum(v is not None for v in new["rr"])
    if has != had:
        parts.append(f"rates {had} → {has}")
    elif new["err"] is not None and old["err"] is not None:
        d = new["err"] - old["err"]
        if abs(d) >= 0.05:
            parts.append(f"err {d:+.2f}")
    a, b = _frac(new["normal"]), _frac(old["normal"])
    if a is not None and b is not None and abs(a - b) >= 0.005:
        parts.append(f"normal {100 * (a - b):+.0f} pp")
    h, g = _frac(new["hold"]), _frac(old["hold"])
    if h is not None and g is not None and abs(h - g) >= 0.005:
        parts.append(f"hold {100 * (h - g):+.0f} pp")
    if new["breathing"] != old["breathing"] and old["breathing"] != ["–"]:  # "–": no verdict
        parts.append("/".join(old["breathing"]) + " → " + "/".join(new["breathing"]))
    return ", ".join(parts) or "="


def summarize(rows: list[dict], names: list[str], meta: dict) -> str:
    """The results file: per split the summary table and the per-cell table."""
    releases = [n for n in names if n != WORKING]
    deltas = releases if WORKING in names else []
    lines = [
        "# Pinned releases and the working tree, tuning and held-out splits (issue 21)",
        "",
        f"Command: `{meta['command']}`; working tree at `{meta['commit']}` (src hash "
        f"`{meta['src_hash']}`); releases {', '.join(f'`{n}`' for n in releases)}; simulator "
        f"v{SIMULATOR_VERSION}; {meta['machine']}; {meta['videos']} videos, "
        f"{meta['fresh']} analyses run ({meta['cached']} from the cache), wall "
        f"{meta['wall_s']:.0f} s (rendering {meta['render_s']:.0f} s; one analysis "
        f"{_fmt(meta['per_analysis_s'], 1)} s on average, {JOBS} at a time).",
        "",
        "Every tree analyses the same videos through its own `python -m rrmon analyze`. "
        'Breathing videos are the protocol and steady ones; "within 2 BPM" counts over all '
        "of them (no rate is a miss), the MAE over those with a rate. Window phases come from "
        "the simulator's per-second truth (`accuracy.window_truth`). Thresholds are to be "
        "chosen on `tune`; `heldout` is the split to report.",
    ]
    for split in SPLITS:
        sel = [r for r in rows if r["split"] == split]
        if not sel:
            continue
        s = {n: scores(sel, n) for n in names}
        lines += ["", f"## Split `{split}` ({len(sel)} videos)", ""]
        lines += _table(names, list(SUMMARY_ROWS), s)
        cells = {n: cell_scores(sel, n) for n in names}
        lines += [
            "",
            f"### Per cell, `{split}`",
            "",
            "Each tree: final RR (BPM) · normal windows accepted · hold windows (> ½ inside) "
            "rejected · breathing verdict, most common rejection of normal windows. Δ: the "
            "working tree against each release (final-RR error, acceptance in percentage "
            "points, verdict; `=` unchanged).",
            "",
            "| cell | truth | " + " | ".join(names)
            + "".join(f" | Δ vs {n}" for n in deltas) + " |",
            "|---|---|" + "---|" * (len(names) + len(deltas)),
        ]  # fmt: skip
        for key, c in cells[names[-1]].items():
            truth = " ".join(_fmt(v, 1) for v in c["expected"])
            row = [key, truth, *(_cell_text(cells[n][key]) for n in names)]
            row += [_delta(c, cells[n][key]) for n in deltas]
            lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "## Videos",
        "",
        "| split | video | cell | truth | look |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['split']} | {r['video']} | {r['cell']} | {_fmt(r['expected'], 1)} "
            f"| {r['look']} |"
        )
    return "\n".join(lines) + "\n"


def run(splits: Iterable[str], quick: bool) -> tuple[list[dict], list[str], dict]:
    t_start = time.perf_counter()
    cells = [c for sp in splits for c in grid(sp, quick)]
    where = CACHE / "heldout-videos" / simulator_hash()
    videos = []
    t0 = time.perf_counter()
    for c in cells:
        videos.append(video_for(c, where))
    render_s = time.perf_counter() - t0
    trees = {pin: release_tree(pin) for pin in RELEASES}
    trees[WORKING] = REPO
    keys = {name: src_hash(tree) for name, tree in trees.items()}  # equal sources share
    first = {key: name for name, key in reversed(keys.items())}  # one tree per source
    jobs = [(name, i) for i in range(len(cells)) for name in first.values()]
    done: dict[tuple[str, int], dict] = {}
    fresh, took = 0, []

    def one(job: tuple[str, int]) -> tuple[tuple[str, int], dict, bool, float]:
        name, i = job
        return (job, *analyse(trees[name], keys[name], videos[i][0], cells[i]))

    with ThreadPoolExecutor(JOBS) as pool:
        for (name, i), report, cached, secs in pool.map(one, jobs):
            done[(keys[name], i)] = report
            if not cached:
                fresh += 1
                took.append(secs)
                print(f"{name:>12}: {videos[i][0].name}: {report.get('status')} "
                      f"{report.get('rr_bpm')} ({secs:.0f} s)", flush=True)  # fmt: skip
    reports = {(n, i): done[(keys[n], i)] for n in trees for i in range(len(cells))}
    names = list(trees)
    rows = [
        make_row(c, videos[i][0], videos[i][1], {n: reports[(n, i)] for n in names})
        for i, c in enumerate(cells)
    ]
    meta = {
        "commit": commit_id(),
        "src_hash": keys[WORKING],
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "videos": len(cells),
        "fresh": fresh,
        "cached": len(jobs) - fresh,
        "wall_s": time.perf_counter() - t_start,
        "render_s": render_s,
        "per_analysis_s": float(np.mean(took)) if took else None,
    }
    return rows, names, meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=(*SPLITS, "both"), default="both")
    ap.add_argument("--quick", action="store_true", help=f"{len(QUICK)} videos per split")
    ap.add_argument("--out", type=Path, default=None, help="results file (Markdown)")
    args = ap.parse_args()
    splits = SPLITS if args.split == "both" else (args.split,)
    out = args.out or ROOT / "results" / ("heldout-quick.md" if args.quick else "heldout.md")
    rows, names, meta = run(splits, args.quick)
    flags = f" --split {args.split}" + (" --quick" if args.quick else "")
    meta["command"] = f"python benchmarks/heldout.py{flags}"
    text = summarize(rows, names, meta)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    sys.exit(main())
