"""Gaits nobody tuned to: drawn trots and wheeled vibration with a rolling shutter (issue 31).

    python benchmarks/gaits.py [--out benchmarks/results/gaits.md]

``benchmarks/motion.py`` moves the camera with each platform's own figures, which the
ego-motion stage was developed on. Here every gait is drawn from a seed no other
benchmark or test uses (``rrmon simulate --gait drawn``: a trot's step frequency
1.5–3 Hz, its bob, pitch, roll, yaw, footfall jolts and heading wander from half to two
or three times the platform's; a wheeled robot's vibration and wander likewise), and the
camera reads its rows out over 30 ms (``--rolling-shutter 30``), which skews every
frame by the motion during the read-out. Each video has its still-camera twin, as in
``motion.py`` (whose ``video`` and ``score`` this uses; videos cached in the same
folder). The dangerous error is a wrong ``ok``: a session rate more than 2 BPM off the
truth with status ``ok``, or any rate for a person who does not breathe.
Numbers are measured, never edited.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from motion import CACHE, FPS, RESOLUTION, WITHIN_BPM, Case, commit_id, fmt, score, video  # noqa: E402

from rrmon.config import Modality  # noqa: E402
from rrmon.simulate.robot import RobotMotion, gait_of  # noqa: E402

ROOT = Path(__file__).resolve().parent
SEEDS = range(900, 908)  # used by nothing else: gaits nobody tuned to
READOUT_MS = 30.0
RATES = (12.0, 14.0, 16.0, 18.0, 20.0, 13.0, 15.0, 17.0)
DISTANCES = (2.0, 3.0, 4.0)


def cases() -> list[Case]:
    trot = RobotMotion("trot", gait="drawn", rolling_shutter_ms=READOUT_MS)
    wheels = RobotMotion("wheeled", gait="drawn", rolling_shutter_ms=READOUT_MS)
    out = [
        Case(
            f"trot RGB {DISTANCES[i % 3]:g} m, gait {seed}",
            trot,
            dict(distance_m=DISTANCES[i % 3], breathing=f"steady:{RATES[i]:g}", seed=seed),
        )
        for i, seed in enumerate(SEEDS)
    ]
    out += [
        Case(
            f"trot low-light 3 m, gait {seed}",
            trot,
            dict(
                distance_m=3.0,
                breathing="steady:15",
                seed=seed,
                modality=Modality.LOWLIGHT,
                environment="outdoor-dark",
            ),
            platform="vision60",
        )  # fmt: skip
        for seed in (910, 911)
    ]
    out += [
        Case(
            f"wheeled 2 m, vibration {seed}",
            wheels,
            dict(distance_m=2.0, breathing="steady:19", seed=seed, camera="husky-oakd"),
            platform="husky",
        )
        for seed in (920, 921)
    ]
    out += [
        Case(
            f"still person, trot 3 m, gait {seed}",
            trot,
            dict(distance_m=3.0, breathing="steady:14+hold:0.5-44.5", seed=seed),
            duration_s=45.0,
        )
        for seed in (930, 931)
    ]
    return out


def figures(case: Case) -> str:
    g = gait_of(case.robot, case.platform, case.kw["seed"])
    if not g.legged:
        return f"vibration {g.vibration_rad * 1e3:.2f} mrad"
    return (
        f"{g.step_hz:.2f} Hz, bob {g.bob_m * 100:.1f} cm, roll {g.roll_deg:.2f}°, "
        f"yaw {g.yaw_deg:.2f}°, jolt {g.jolt_rad * 1e3:.2f} mrad"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "gaits.md")
    args = ap.parse_args()
    CACHE.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    lines = [
        "# Gaits nobody tuned to (issue 31)",
        "",
        f"`python benchmarks/gaits.py` at commit `{commit_id()}`, {platform.machine()} "
        f"(Python {platform.python_version()}), simulator videos {RESOLUTION[0]}×"
        f"{RESOLUTION[1]} at {FPS:g} fps, a {READOUT_MS:g} ms rolling shutter, pose on "
        "the CPU. Each gait drawn from its seed (`rrmon simulate --gait drawn`).",
        "",
        "| video | gait | camera | windows | moving | accepted | within 2 BPM | final RR "
        "(truth) | status | error |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    wrong_ok, wrong_windows, accepted, moving_rows = 0, 0, 0, []
    for case in cases():
        for moving in (True, False):
            path, doc = video(case, moving)
            r = score(case, path, doc)
            label = "moving" if moving else "still twin"
            lines.append(
                f"| {case.name} | {figures(case) if moving else '—'} | {label} | {r['windows']} "
                f"| {r['moving']} | {r['accepted']} | {r['within']}/{r['accepted']} "
                f"| {fmt(r['final'])} ({fmt(r['truth'])}) | {r['status']} "
                f"| {fmt(r['error'], '.2f')} |"
            )
            if not moving:
                continue
            moving_rows.append(r)
            accepted += r["accepted"]
            wrong_windows += r["accepted"] - r["within"] if r["breathes"] else r["accepted"]
            off = r["error"] is not None and r["error"] > WITHIN_BPM
            wrong_ok += r["status"] == "ok" and (off or not r["breathes"])
            print(case.name, r["final"], r["status"], file=sys.stderr)
    lines += [
        "",
        f"While the camera moved: {accepted} windows accepted, {wrong_windows} of them more "
        f"than {WITHIN_BPM:g} BPM from the truth (or from a person who did not breathe); "
        f"session rates `ok` and wrong: {wrong_ok} of {len(moving_rows)}; `absent` while "
        f"moving: {sum(m['absent_moving'] for m in moving_rows)} windows. "
        f"{time.perf_counter() - started:.0f} s.",
        "",
    ]
    args.out.write_text("\n".join(lines))
    print(args.out)


if __name__ == "__main__":
    main()
