"""The robot moves: rates while it trots, approaches and drives, or an honest rejection (issue 22).

    python benchmarks/motion.py [--quick] [--out benchmarks/results/motion.md]

Simulated videos (``rrmon simulate --robot-motion …``, 640×360 at 10 fps), each with a
still-camera twin (the same scene and seed, ``--robot-motion none``):

* trotting in place (SPOT) in RGB at 2 and 4 m, in low light (Vision 60, outdoors
  at night) at 3 m, and in NIR (indoors, dark) and thermal at 3 m;
* an approach from 6 to 3 m at 0.5 m/s, then standing still;
* a wheeled robot (Husky) driving at 2 m;
* SPOT stepping 0.3 m side to side at 3 m with its camera kept on the subject, the
  background 3 m behind the subject sliding by parallax (the one motion the scene's
  motion does not explain at the chest);
* the paper's protocol (normal, 20 s breath-hold, deep) while trotting at 3 m;
* a still person (a breath-hold for the whole video) while trotting, during an
  approach and stepping sideways: no rate may come out, and never ``absent`` while the
  camera moves.

Per video: the windows accepted, those within 2 BPM of the truth (the per-second truth
over the window), the rejected ones by reason, the windows more than half inside a hold
and how many of them were rejected, the final RR and its error; for the approach, the
first window that starts after the robot stopped and the first accepted one.

A 30 fps trot scored with the tracker paced at ``ego.max_fps`` (15 Hz, the default)
and on every frame (the baseline). Cost: ``rrmon analyze`` of a 1080p30 SPOT trot
without ego-motion (the baseline), with it on every frame and paced, measured in the
same run, alternating, and ``EgoTracker.step`` timed alone on the decoded frames.
Videos are cached in ``benchmarks/.cache/motion``.
Numbers are measured, never edited.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from rrmon.config import Modality
from rrmon.evaluate.reference import HOLD, read_sidecar
from rrmon.motion.camera import EgoTracker
from rrmon.session.analysis import Request, analyze
from rrmon.simulate import Scenario, simulate
from rrmon.simulate.robot import RobotMotion
from rrmon.sources.file import FileSource

ROOT = Path(__file__).resolve().parent
CACHE = ROOT / ".cache" / "motion"
RESOLUTION, FPS = (640, 360), 10.0
WITHIN_BPM = 2.0


@dataclass(frozen=True)
class Case:
    name: str
    robot: RobotMotion
    kw: dict = field(default_factory=dict)
    platform: str = "spot"
    duration_s: float = 60.0


def cases(quick: bool) -> list[Case]:
    trot = RobotMotion("trot")
    approach = RobotMotion("approach", approach_to_m=3.0, approach_start_s=5.0)
    lowlight = dict(modality=Modality.LOWLIGHT, environment="outdoor-dark")
    out = [
        Case("trot RGB 2 m", trot, dict(distance_m=2.0, breathing="steady:13.3")),
        Case("trot RGB 4 m", trot, dict(distance_m=4.0, breathing="steady:16", seed=1)),
        Case(
            "trot low-light 3 m",
            trot,
            dict(distance_m=3.0, breathing="steady:14", **lowlight),
            platform="vision60",
        ),  # fmt: skip
        Case(
            "trot NIR 3 m",
            trot,
            dict(
                distance_m=3.0,
                breathing="steady:15",
                modality=Modality.NIR,
                environment="indoor-dark",
                seed=2,
            ),
        ),  # fmt: skip
        Case(
            "trot thermal 3 m",
            trot,
            dict(distance_m=3.0, breathing="steady:12", modality=Modality.THERMAL, seed=3),
        ),  # fmt: skip
        Case("approach 6→3 m", approach, dict(distance_m=6.0, breathing="steady:18")),
        Case(
            "wheeled 2 m",
            RobotMotion("wheeled"),
            dict(distance_m=2.0, breathing="steady:21.4", camera="husky-oakd"),
            platform="husky",
        ),  # fmt: skip
        Case(
            "sidestep RGB 3 m (parallax)",
            RobotMotion("sidestep"),
            dict(distance_m=3.0, breathing="steady:15", seed=4),
        ),  # fmt: skip
        Case(
            "protocol while trotting 3 m",
            trot,
            dict(distance_m=3.0, breathing="paper"),
            duration_s=70.0,
        ),  # fmt: skip
        Case(
            "still person, trot 3 m",
            trot,
            dict(distance_m=3.0, breathing="steady:14+hold:0.5-44.5"),
            duration_s=45.0,
        ),  # fmt: skip
        Case(
            "still person, approach 6→3 m",
            approach,
            dict(distance_m=6.0, breathing="steady:14+hold:0.5-44.5"),
            duration_s=45.0,
        ),  # fmt: skip
        Case(
            "still person, sidestep 3 m",
            RobotMotion("sidestep"),
            dict(distance_m=3.0, breathing="steady:14+hold:0.5-44.5", seed=4),
            duration_s=45.0,
        ),  # fmt: skip
    ]
    return out[:3] if quick else out


def video(case: Case, moving: bool) -> tuple[Path, dict]:
    robot = case.robot if moving else RobotMotion("none")
    tag = "".join(c if c.isalnum() else "_" for c in case.name) + ("" if moving else "_still")
    path = CACHE / f"{tag}.mp4"
    sc = Scenario(resolution=RESOLUTION, fps=FPS, duration_s=case.duration_s, robot=robot,
                  **case.kw)  # fmt: skip
    if path.exists() and path.with_suffix(".json").exists():
        doc = json.loads(path.with_suffix(".json").read_text())
        if (
            doc["scenario"]["robot"] == asdict(robot)
            and doc["scenario"]["breathing"] == sc.breathing
        ):
            return path, doc
    return path, simulate(sc, path)


def score(case: Case, path: Path, doc: dict, overrides: dict | None = None) -> dict:
    report, _ = analyze(
        Request(
            inputs={Modality(doc["camera"]["modality"]): str(path)},
            platform=case.platform,
            overrides=overrides or {},
        )
    )
    truth = read_sidecar(path.with_suffix(".json"))
    windows = report["windows"]
    rows = []
    for w in windows:
        ref = truth.window_rate(w["start_s"], w["end_s"])
        rows.append((w, ref, truth.window_phase(w["start_s"], w["end_s"]) == HOLD))
    accepted = [(w, ref) for w, ref, _ in rows if w["accepted"]]
    good = [1 for w, ref in accepted if ref is not None and abs(w["rr_bpm"] - ref) <= WITHIN_BPM]
    hold = [w for w, _, h in rows if h]
    reasons = Counter(w["reason"] for w in windows if not w["accepted"])
    final = report["rr_bpm"]
    err = None if final is None or truth.rr_bpm is None else abs(final - truth.rr_bpm)
    out = {
        "windows": len(windows),
        "accepted": len(accepted),
        "within": len(good),
        "reasons": dict(reasons),
        "hold": len(hold),
        "hold_rejected": sum(not w["accepted"] for w in hold),
        "absent_moving": sum(
            w["breathing"] == "absent" and bool(w["camera_moving"]) for w in windows
        ),
        "moving": sum(bool(w["camera_moving"]) for w in windows),
        "final": final,
        "status": report["status"],
        "error": err,
        "truth": truth.rr_bpm,
        "breathes": any(ref is not None for _, ref, _ in rows),
    }
    robot = doc.get("robot_motion")
    if robot and robot["kind"] == "approach":
        stop = next(
            (i / FPS for i, m in enumerate(robot["frames"]["moving"]) if i / FPS > 5 and not m),
            None,
        )
        after = [w for w, _, _ in rows if stop is not None and w["start_s"] >= stop]
        first_ok = next((w for w in after if w["accepted"]), None)
        out["stop_s"] = stop
        out["first_after_stop"] = None if not after else after[0]["accepted"]
        out["first_ok_after_stop_s"] = None if first_ok is None else first_ok["end_s"]
    return out


EVERY_FRAME = {"max_fps": 1000.0}  # the tracker on every frame, as before ego.max_fps
COST_RUNS = {
    "off": {"enabled": False},
    "every frame": EVERY_FRAME,
    "no torso": {"follow_torso": False},  # paced, the blocks on the camera's motion alone
    "paced": {},
}


def cost(seconds: float, repeats: int) -> dict:
    """Ego-motion at 1080p: the whole ``analyze`` without it (the baseline), with it on
    every frame, paced at ``ego.max_fps`` without following the torso, and paced (the
    default), measured in the same run, alternating, median of ``repeats``; the stage
    times of the default, and ``EgoTracker.step`` alone per frame."""
    path = CACHE / "cost_trot_1080p.mp4"
    if not path.exists():
        simulate(Scenario(duration_s=seconds, distance_m=3.0, breathing="steady:14",
                          robot=RobotMotion("trot")), path)  # fmt: skip
    walls: dict[str, list[float]] = {k: [] for k in COST_RUNS}
    timing: dict = {}
    for _ in range(repeats):
        for name, ego in COST_RUNS.items():
            t0 = time.perf_counter()
            report, _ = analyze(Request(inputs={Modality.RGB: str(path)}, platform="spot",
                                        overrides={"ego": ego}))  # fmt: skip
            walls[name].append(time.perf_counter() - t0)
            if name == "paced":
                timing = report["timing"]
    tracker = EgoTracker()
    spent, n = 0.0, 0
    for f in FileSource(path):
        t1 = time.perf_counter()
        tracker.step(f, [(800, 200, 1100, 1000)])
        spent, n = spent + time.perf_counter() - t1, n + 1
    return {
        "frames": n,
        "wall_s": {k: float(np.median(v)) for k, v in walls.items()},
        "timing": timing,
        "step_ms": 1e3 * spent / max(n, 1),
    }


def paced_accuracy() -> tuple[dict, dict]:
    """A 30 fps trot scored with the tracker paced at ``ego.max_fps`` and on every frame
    (the baseline), on the same video."""
    sc = Scenario(resolution=RESOLUTION, fps=30.0, duration_s=60.0, distance_m=3.0,
                  breathing="steady:15", robot=RobotMotion("trot"), seed=4)  # fmt: skip
    path = CACHE / "trot_RGB_3_m_30fps.mp4"
    doc = json.loads(path.with_suffix(".json").read_text()) if path.exists() else None
    if doc is None or doc["scenario"]["robot"] != asdict(sc.robot):
        doc = simulate(sc, path)
    case = Case("trot RGB 3 m, 30 fps", sc.robot)
    return score(case, path, doc), score(case, path, doc, overrides={"ego": EVERY_FRAME})


def commit_id() -> str:
    out = subprocess.run(
        ["git", "describe", "--always", "--dirty"], capture_output=True, text=True, cwd=ROOT
    )
    return out.stdout.strip() or "unknown"


def fmt(v, spec=".1f") -> str:
    return "—" if v is None else format(v, spec)


def table(results: list[tuple[Case, dict, dict]]) -> list[str]:
    lines = [
        "| video | camera | windows | moving | accepted | within 2 BPM | rejected (reason: n) "
        "| hold windows rejected | final RR (truth) | error |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case, moving, still in results:
        for label, r in (("moving", moving), ("still twin", still)):
            reasons = ", ".join(f"{k}: {v}" for k, v in sorted(r["reasons"].items())) or "—"
            hold = f"{r['hold_rejected']}/{r['hold']}" if r["hold"] else "—"
            lines.append(
                f"| {case.name} | {label} | {r['windows']} | {r['moving']} | {r['accepted']} "
                f"| {r['within']}/{r['accepted']} | {reasons} | {hold} "
                f"| {fmt(r['final'])} ({fmt(r['truth'])}) | {fmt(r['error'], '.2f')} |"
            )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="three videos, no cost run")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "motion.md")
    ap.add_argument("--cost-seconds", type=float, default=8.0)
    ap.add_argument("--cost-repeats", type=int, default=5, help="alternating runs per setting")
    args = ap.parse_args()
    CACHE.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results = []
    for case in cases(args.quick):
        row = []
        for moving in (True, False):
            path, doc = video(case, moving)
            row.append(score(case, path, doc))
        results.append((case, row[0], row[1]))
        print(case.name, row[0]["final"], row[1]["final"], file=sys.stderr)
    lines = [
        "# The robot moves: rate or camera_motion (issue 22)",
        "",
        f"`python benchmarks/motion.py` at commit `{commit_id()}`, "
        f"{platform.machine()} ({platform.python_version()}), simulator videos "
        f"{RESOLUTION[0]}×{RESOLUTION[1]} at {FPS:g} fps, pose on CPU.",
        "",
        *table(results),
        "",
    ]
    moving_rows = [m for _, m, _ in results]
    acc = sum(m["accepted"] for m in moving_rows)
    wrong = sum(m["accepted"] - m["within"] for m in moving_rows if m["breathes"])
    wrong += sum(m["accepted"] for m in moving_rows if not m["breathes"])
    lines += [
        f"While the camera moved: {acc} windows accepted, {wrong} of them more than "
        f"{WITHIN_BPM:g} BPM from the truth (or from a person who did not breathe); "
        f"`absent` while moving: {sum(m['absent_moving'] for m in moving_rows)} windows.",
        "",
    ]
    for case, m, _ in results:
        if "stop_s" in m:
            lines.append(
                f"- {case.name}: the robot stopped at {fmt(m['stop_s'])} s; the first window "
                f"starting after it was {'accepted' if m['first_after_stop'] else 'rejected'}; "
                f"first accepted window after the stop ends at {fmt(m['first_ok_after_stop_s'])} s."
            )
    if not args.quick:
        paced, every = paced_accuracy()
        lines += [
            "",
            "## The motion measured at 15 Hz on a 30 fps camera (`ego.max_fps`)",
            "",
            "The same 60 s SPOT trot (RGB, 3 m, 15 BPM, 640×360 at 30 fps), the tracker on "
            "every frame (the baseline) and paced at `ego.max_fps` (15 Hz, the default: "
            "every other frame carried on at its velocity):",
            "",
            "| tracker | windows | moving | accepted | within 2 BPM | rejected (reason: n) "
            "| final RR (truth) | error |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for label, r in (("every frame", every), ("paced, 15 Hz", paced)):
            reasons = ", ".join(f"{k}: {v}" for k, v in sorted(r["reasons"].items())) or "—"
            lines.append(
                f"| {label} | {r['windows']} | {r['moving']} | {r['accepted']} "
                f"| {r['within']}/{r['accepted']} | {reasons} "
                f"| {fmt(r['final'])} ({fmt(r['truth'])}) | {fmt(r['error'], '.2f')} |"
            )
        c = cost(args.cost_seconds, args.cost_repeats)
        w = c["wall_s"]
        ratio = {k: v / w["off"] for k, v in w.items()}
        lines += [
            "",
            "## Cost at 1080p30 (SPOT RGB, trotting)",
            "",
            f"`rrmon analyze` of {args.cost_seconds:g} s of simulated 1920×1080 at 30 fps, "
            f"median of {args.cost_repeats} alternating runs: {w['off']:.2f} s without "
            f"ego-motion (`ego.enabled: false`, the baseline of this run), "
            f"{w['every frame']:.2f} s with it on every frame (**×{ratio['every frame']:.2f}**), "
            f"{w['no torso']:.2f} s paced at 15 Hz without following the torso "
            f"(`ego.follow_torso: false`, **×{ratio['no torso']:.2f}**), {w['paced']:.2f} s "
            f"paced, the default (**×{ratio['paced']:.2f}**, "
            f"{100 * (ratio['paced'] - 1):+.0f} %). Stages of the default: "
            + ", ".join(f"{k} {v:.2f}" for k, v in c["timing"].items())
            + f". `EgoTracker.step` alone on decoded 1080p frames: {c['step_ms']:.1f} ms per frame "
            "(a 320-px gray copy of the luma plane; the machine is shared, so times vary).",
        ]
    lines += ["", f"Benchmark run time {time.perf_counter() - started:.0f} s.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
