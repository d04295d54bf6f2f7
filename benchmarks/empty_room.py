"""Does an empty room stay ``no_person``? (issue 31, item 5)

    python benchmarks/empty_room.py [--seeds 3] [--modalities rgb,nir,thermal,lowlight]
        [--crf 35] [--duration 40] [--out benchmarks/results/empty_room.md]

Renders the held-out benchmark's empty room (``heldout.empty_room``: the split's room,
sensor, optics, shake and encoder with nobody in it) for each modality and seed, with
the compression ``--crf`` (0: the seed's draw) and the modality's own environment
(``accuracy.ENV``), and analyses each through the command line as the held-out
benchmark does. A video fails when its status is not ``no_person``; the table says what
the phantom was made of: the pass that found it (``pose.pass``), the ROI's method
(keypoints or the motion map), how many detections saw somebody, and where the pose
stage failed. Videos are cached in ``benchmarks/.cache/empty-room``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from heldout import PLATFORM, empty_room  # noqa: E402

from rrmon.simulate.randomize import draw  # noqa: E402

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent
CACHE = ROOT / ".cache" / "empty-room"
FIRST_SEED = 31_500


def video(mod: str, seed: int, crf: int, duration_s: float) -> Path:
    """The empty room of ``seed`` seen in ``mod`` (cached)."""
    path = CACHE / f"empty_{mod}_s{seed}_crf{crf}_{duration_s:g}s.mp4"
    if not path.exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        _, var = draw(seed)
        if crf:
            var = replace(var, crf=crf)
        cell = dict(modality=mod, seed=seed, duration_s=duration_s)
        empty_room(path, cell, var)
    return path


def analyse(path: Path, mod: str) -> dict:
    """The working tree's report on ``path`` through its command line."""
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report.json"
        cmd = [sys.executable, "-m", "rrmon", "analyze", str(path), "--json", str(out),
               "--quiet", "--modality", mod, "--platform", PLATFORM[mod]]  # fmt: skip
        done = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if not out.exists():
            return {"status": f"error {done.returncode}", "stderr": done.stderr[-400:]}
        return json.loads(out.read_text())


def row(mod: str, seed: int, crf: int, report: dict) -> dict:
    pose, roi = report.get("pose") or {}, report.get("roi") or {}
    return dict(
        modality=mod,
        seed=seed,
        crf=crf,
        status=report.get("status"),
        pass_=pose.get("pass"),
        roi_method=roi.get("method"),
        failure_stage=report.get("failure_stage"),
        people_in_view=pose.get("people_in_view"),
        failure=pose.get("failure"),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=FIRST_SEED)
    ap.add_argument("--modalities", default="rgb,nir,thermal,lowlight")
    ap.add_argument("--crf", type=int, default=0, help="x264 CRF (0: the seed's draw)")
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    for mod in args.modalities.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            r = row(mod, seed, args.crf, analyse(video(mod, seed, args.crf, args.duration), mod))
            print(json.dumps(r), flush=True)
            rows.append(r)
    empty = sum(r["status"] == "no_person" for r in rows)
    lines = [
        "# Empty room: `no_person`",
        "",
        f"{empty} of {len(rows)} empty rooms `no_person` (CRF {args.crf or 'drawn'}, "
        f"{args.duration:g} s).",
        "",
        "| modality | seed | status | pass | ROI | failure stage | pose failure |",
        "|---|---|---|---|---|---|---|",
        *(
            f"| {r['modality']} | {r['seed']} | {r['status']} | {r['pass_']} | "
            f"{r['roi_method']} | {r['failure_stage']} | {r['failure']} |"
            for r in rows
        ),
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
