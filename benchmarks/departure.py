"""Is a subject who leaves called gone, and one the detector misses kept? (issue 31)

    python benchmarks/departure.py [--leave-s 30] [--split heldout] [--out FILE.md]

The held-out benchmark's videos (``benchmarks/heldout.py``: one seed of every cell
with a person of the split, rendered into its cache) are analysed twice through the command line,
as that benchmark does: as they are (the subject stays throughout), and *spliced*: the
video up to ``--leave-s``, then the same seed's room with nobody in it
(``heldout.room_frames`` with the wall at the subject's distance and the camera's pitch:
the scene the camera would see once the person walked out), re-encoded losslessly
enough (x264 CRF 18) not to add a step of its own. Scored per video: whether the report
warns "left the view", when, and how many windows after the departure are
``subject_lost`` (the splice should reject every one) and how many windows of the video
as it is are (a subject who stays should have none); ``pose.misses_kept`` counts the
missed detections the unchanged view overruled (``rrmon.pose.appearance``).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import av
import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accuracy import commit_id  # noqa: E402
from empty_room import analyse  # noqa: E402  (the same command line)
from heldout import (  # noqa: E402
    CACHE,
    CELLS,
    FIRST_SEED,
    RESOLUTION,
    cell_key,
    room_frames,
    simulator_hash,
    video_for,
)

from rrmon.simulate.randomize import draw, seeds  # noqa: E402

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent
SPLICED = CACHE / "departure"
LEFT = re.compile(r"left the view at t=([0-9.]+) s")


def person_cells(split: str) -> list[dict]:
    """One seed of every cell of ``split`` with a person in it (heldout.py's grid)."""
    own = seeds(split, len(CELLS), FIRST_SEED)
    out = []
    for i, (kind, mod, d, pose, breathing, dur) in enumerate(CELLS):
        if kind != "empty":
            out.append(dict(split=split, kind=kind, modality=mod, distance_m=float(d), pose=pose,
                            breathing=breathing, duration_s=dur, seed=own[i]))  # fmt: skip
    return out


def spliced(video: Path, doc: dict, cell: dict, leave_s: float) -> Path:
    """``video`` up to ``leave_s``, then its room empty (cached in ``SPLICED``)."""
    out = SPLICED / f"{video.stem}_leaves{leave_s:g}.mp4"
    if out.exists():
        return out
    SPLICED.mkdir(parents=True, exist_ok=True)
    _, var = draw(cell["seed"])
    pitch = np.radians(doc["geometry"]["pitch_deg"])
    resolution = RESOLUTION if cell["modality"] != "thermal" else None
    _, room = room_frames(cell, var, cell["distance_m"], pitch, resolution)
    tmp = out.with_suffix(".part.mp4")
    with av.open(str(video)) as src, av.open(str(tmp), "w") as dst:
        stream = src.streams.video[0]
        enc = dst.add_stream("libx264", rate=stream.average_rate)
        enc.width, enc.height, enc.pix_fmt = stream.width, stream.height, "yuv420p"
        enc.options = {"crf": "18", "preset": "ultrafast"}
        for k, (frame, empty) in enumerate(zip(src.decode(stream), room, strict=False)):
            gone = k / float(stream.average_rate) >= leave_s
            rgb = (
                cv2.cvtColor(empty, cv2.COLOR_YUV2RGB_I420)
                if gone
                else frame.to_ndarray(format="rgb24")
            )
            for packet in enc.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                dst.mux(packet)
        for packet in enc.encode():
            dst.mux(packet)
    tmp.replace(out)
    return out


def report(path: Path, mod: str) -> dict:
    """``empty_room.analyse``'s report on ``path``; a failed analysis stops the benchmark."""
    got = analyse(path, mod)
    if "stderr" in got:
        raise SystemExit(f"{path.name}: {got['status']}: {got['stderr']}")
    return got


def score(report: dict, leave_s: float | None) -> dict:
    """When the report called the subject gone, and its windows ``subject_lost`` after
    ``leave_s`` (all of the video's without one)."""
    when = [float(m.group(1)) for w in report["warnings"] if (m := LEFT.search(w))]
    after = [w for w in report["windows"] if leave_s is None or w["end_s"] > leave_s + 5.0]
    lost = sum(w["reason"] == "subject_lost" for w in after)
    return {"status": report["status"], "gone_at": when[0] if when else None, "after": len(after),
            "lost": lost, "kept": report["pose"].get("misses_kept"),
            "detected": report["pose"].get("pass") is not None
            or (report.get("roi") or {}).get("method") is not None}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--leave-s", type=float, default=30.0, help="when the subject leaves")
    ap.add_argument("--split", default="heldout")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "departure.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    where = CACHE / "heldout-videos" / simulator_hash()
    rows = []
    for cell in person_cells(args.split):
        video, doc = video_for(cell, where)
        stays = score(report(video, cell["modality"]), None)
        leaving = spliced(video, doc, cell, args.leave_s)
        leaves = score(report(leaving, cell["modality"]), args.leave_s)
        rows.append((cell_key(cell), cell["seed"], stays, leaves))
        print(cell_key(cell), stays, leaves, flush=True)
    f = lambda v: "–" if v is None else f"{v:g}"  # noqa: E731
    seen = [r for r in rows if r[2]["detected"]]
    lines = [
        "# Departures and missed detections (`benchmarks/departure.py`, issue 31)",
        "",
        f"Tree `{commit_id()}`; split `{args.split}`, one seed per cell with a person; the subject "
        f"leaves at {args.leave_s:g} s in the spliced copy; wall {time.perf_counter() - t0:.0f} s.",
        "",
        f"- Subjects found (pose or the motion map): {len(seen)} of {len(rows)}.",
        f"- Staying subjects called gone: {sum(r[2]['gone_at'] is not None for r in seen)}; "
        f"their windows `subject_lost`: {sum(r[2]['lost'] for r in seen)} of "
        f"{sum(r[2]['after'] for r in seen)}.",
        f"- Leaving subjects called gone: {sum(r[3]['gone_at'] is not None for r in seen)}, "
        f"within 5 s of leaving: "
        f"{sum(r[3]['gone_at'] is not None and r[3]['gone_at'] <= args.leave_s + 5 for r in seen)};"
        f" their windows ending 5 s or more after it `subject_lost`: "
        f"{sum(r[3]['lost'] for r in seen)} of {sum(r[3]['after'] for r in seen)}.",
        "",
        "| cell | seed | stays: status | called gone at | windows lost | misses kept "
        "| leaves: status | called gone at | windows after lost | misses kept |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, seed, a, b in rows:
        lines.append(
            f"| {key} | {seed} | {a['status']} | {f(a['gone_at'])} | {a['lost']}/{a['after']} | "
            f"{f(a['kept'])} | {b['status']} | {f(b['gone_at'])} | {b['lost']}/{b['after']} | "
            f"{f(b['kept'])} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
