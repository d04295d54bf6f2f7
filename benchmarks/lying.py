"""Lying subjects: what the detection passes, the chest band and the motion map buy (issue 13).

    python benchmarks/lying.py [--quick] [--seeds 2] [--out benchmarks/results/lying.md]

Three measurements, each against a baseline measured in the same run:

1. **Rotated photographs.** ``bus.jpg`` and ``zidane.jpg`` (bundled with ultralytics) are
   turned by 90° and 270° (a person lying head left or right) and scaled to the size a
   person has at 2–8 m in the Vision 60's RGB camera (960×540, 90°), on a plain textured
   floor. Each detection pass is run alone and the pass runner with its default passes;
   a pass succeeds when it gives a chest ROI inside the person's true box.
2. **Simulated lying videos** (``rrmon simulate --pose lying``; simulator version 2 or
   later: a volumetric body, supine or on the side, head left or right, legs maybe
   covered) in RGB, NIR and low-light at 2–8 m. Per video: a few frames through each
   pass alone (upright, turned, enlarged crop around the true box) with the old chest
   ROI rule (torsos narrower than 0.15 × their length rejected) and the new one; then the
   whole analysis with the upright pass only and no motion map (``baseline``) and with
   the defaults: subject found, RR within ±1 BPM, failure stage, the pass, the ROI method.
3. **Standing and seated subjects**, the same two settings: nothing may get worse.
4. **Negative controls** through the whole analysis: a lying person who does not
   breathe (a hold for the whole video), an empty room, and both with the camera swaying
   1 px at 15 BPM (a platform oscillating at a breathing rate). None may give a rate.

Videos are cached in ``benchmarks/.cache/lying``. Numbers are measured, never edited.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import av
import cv2
import numpy as np

from rrmon.config import Modality, load_profile
from rrmon.pose.backends import load_pose
from rrmon.pose.passes import View, crop_view, find_subject
from rrmon.pose.roi import MIN_ASPECT, ChestRoi, chest_roi
from rrmon.pose.types import choose_subject
from rrmon.session.analysis import Request, analyze
from rrmon.simulate.person import PHOTOS

ROOT = Path(__file__).resolve().parent
CACHE = ROOT / ".cache" / "lying"
ENV = {"rgb": "indoor-lit", "nir": "indoor-dark", "lowlight": "outdoor-dark"}
PLATFORM = {"rgb": "spot", "nir": "spot", "lowlight": "vision60"}
BASELINE = {"pose": {"passes": ["upright"], "motion_map_s": 0}}
SWAY_CROP = 4  # pixels cut from each side of a swayed frame
SINGLE = ("upright", "rotated_90", "rotated_270", "crop_x2", "rotated_90_crop_x2")
DURATION_S = 45.0
RESOLUTION, FPS = (640, 360), 10.0
PROFILE = load_profile()
CFG = PROFILE.pose


def simulator_version() -> int:
    """The simulator's version; 1 before the volumetric lying subject (issue 13)."""
    from rrmon.simulate import scenario

    return int(getattr(scenario, "SIMULATOR_VERSION", 1))


def commit_id() -> str:
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty"], capture_output=True, text=True, cwd=ROOT
        )
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


# ----------------------------------------------------------------- 1. rotated photos
def photo_frames(distance: float, turn: int, name: str) -> tuple[np.ndarray, tuple]:
    """A 960×540 frame with the photo's largest person lying ``distance`` m away."""
    rgb = cv2.imread(str(PHOTOS / name))[..., ::-1]
    people = load_pose(CFG).detect(np.ascontiguousarray(rgb))
    person, _ = choose_subject(people, rgb.shape[:2])
    assert person is not None, f"{name}: no person upright"
    x0, y0, x1, y1 = (int(v) for v in person.box)
    pad = int(0.1 * (y1 - y0))
    crop = rgb[max(0, y0 - pad) : y1 + pad, max(0, x0 - pad) : x1 + pad]
    tall_m = 1.75 if name == "bus.jpg" else 1.0  # zidane.jpg shows the upper body
    focal = 480.0  # 960 px, 90° horizontal field of view
    scale = focal * tall_m / distance / (y1 - y0)
    crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    crop = cv2.rotate(
        crop, {90: cv2.ROTATE_90_CLOCKWISE, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}[turn]
    )
    rng = np.random.default_rng(int(distance * 10) + turn)
    floor = cv2.GaussianBlur(rng.normal(0, 1, (540, 960)).astype(np.float32), (0, 0), 6)
    frame = np.repeat((110 + 25 * floor / floor.std())[..., None], 3, axis=2)
    h, w = crop.shape[:2]
    cy = int(270 + focal * 0.6 / distance) - h // 2  # on the ground at that distance
    cx = 480 - w // 2
    cy = int(np.clip(cy, 0, 540 - h))
    frame[cy : cy + h, cx : cx + w] = crop
    return np.clip(frame, 0, 255).astype(np.uint8), (cx, cy, cx + w, cy + h)


def inside(roi: ChestRoi, box: tuple) -> bool:
    x0, y0, x1, y1 = roi.box
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return box[0] <= cx <= box[2] and box[1] <= cy <= box[3]


def single_pass(pose, rgb: np.ndarray, name: str, truth: tuple) -> bool:
    """Whether pass ``name`` alone gives a chest ROI inside ``truth``."""
    if "crop" in name:
        turns = 1 if name.startswith("rotated_90") else 0
        view = crop_view(name, truth, rgb.shape[:2], 2, turns)
    else:
        view = View.whole(name, rgb.shape[:2])
    people = [view.person_to_frame(p) for p in pose.detect(view.image(rgb))]
    person, _ = choose_subject(people, rgb.shape[:2])
    if person is None:
        return False
    roi = chest_roi(person, rgb.shape[:2], CFG)
    return isinstance(roi, ChestRoi) and inside(roi, truth)


def photos(quick: bool) -> list[dict]:
    pose = load_pose(CFG)
    rows = []
    for name in ("bus.jpg", "zidane.jpg"):
        for turn in (90, 270):
            for d in (2.0, 4.0) if quick else (2.0, 4.0, 6.0, 8.0):
                rgb, truth = photo_frames(d, turn, name)
                row = {"photo": name, "turn": turn, "distance_m": d}
                for p in SINGLE:
                    row[p] = single_pass(pose, rgb, p, truth)
                t0 = time.perf_counter()
                out = find_subject(pose, rgb, CFG)
                row["runner_s"] = time.perf_counter() - t0
                row["runner"] = isinstance(out.roi, ChestRoi) and inside(out.roi, truth)
                row["runner_pass"] = out.pass_name
                row["inferences"] = out.inferences
                rows.append(row)
                print("photo", row, flush=True)
    return rows


# ----------------------------------------------------------------- 2. simulated videos
def simulate_cell(cell: dict) -> tuple[Path, dict]:
    from rrmon.simulate import Scenario, simulate

    pose = cell.get("pose", "lying")
    name = "{modality}_{distance_m:g}m_{breathing}_s{seed}".format(**cell).replace(":", "")
    name += f"_{DURATION_S:g}s" + ("" if pose == "lying" else f"_{pose}")
    path = CACHE / f"{name}.mp4"
    side = path.with_suffix(".json")
    if not side.exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        simulate(
            Scenario(
                modality=Modality(cell["modality"]),
                environment=ENV[cell["modality"]],
                resolution=RESOLUTION,
                fps=FPS,
                distance_m=cell["distance_m"],
                pose=pose,
                breathing=cell["breathing"],
                duration_s=DURATION_S,
                seed=cell["seed"],
            ),
            path,
        )
    return path, json.loads(side.read_text())


def sample_frames(path: Path, times: tuple[float, ...]) -> list[np.ndarray]:
    out, want = [], list(times)
    with av.open(str(path)) as c:
        for f in c.decode(c.streams.video[0]):
            if want and f.time >= want[0]:
                out.append(f.to_ndarray(format="rgb24"))
                want.pop(0)
    return out


def old_rule_ok(person) -> bool:
    """Whether the chest ROI rule before issue 13 (aspect ≥ 0.15) accepted the torso."""
    c = CFG.min_keypoint_conf
    pts = [person.point(k, c) for k in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")]
    if any(p is None for p in pts):
        return True  # the partial-keypoint rules did not change
    ls, rs, lh, rh = pts
    width = float(np.linalg.norm(rs - ls))
    length = float(np.linalg.norm((lh + rh) / 2 - (ls + rs) / 2))
    return min(width, length) >= MIN_ASPECT * max(width, length) and max(width, length) >= 4


def frame_passes(pose, path: Path, truth: dict) -> dict:
    """Per-pass success over three frames of the video."""
    box = tuple(truth["geometry"]["box"])
    counts = {p: 0 for p in SINGLE} | {"upright_old_rule": 0, "frames": 0}
    for rgb in sample_frames(path, (5.0, 15.0, 25.0)):
        counts["frames"] += 1
        for p in SINGLE:
            counts[p] += single_pass(pose, rgb, p, box)
        people = pose.detect(rgb)
        person, _ = choose_subject(people, rgb.shape[:2])
        if person is not None and old_rule_ok(person):
            roi = chest_roi(person, rgb.shape[:2], CFG)
            counts["upright_old_rule"] += isinstance(roi, ChestRoi) and inside(roi, box)
    return counts


def analyse(path: Path, modality: str, overrides: dict | None = None) -> dict:
    t0 = time.perf_counter()
    report, _ = analyze(
        Request(
            inputs={Modality(modality): str(path)},
            modality=modality,
            platform=PLATFORM[modality],
            overrides=overrides or {},
        )
    )
    return {
        "status": report["status"],
        "rr_bpm": report["rr_bpm"],
        "failure_stage": report["failure_stage"],
        "pass": report["pose"].get("pass"),
        "inferences": report["pose"].get("inferences"),
        "detections": report["pose"]["detections"],
        "roi_method": report["roi"]["method"],
        "roi_confidence": report["roi"].get("confidence"),
        "pose_s": report["timing"].get("pose_s"),
        "wall_s": time.perf_counter() - t0,
    }


def videos(quick: bool, seeds: int) -> list[dict]:
    if simulator_version() < 2:
        print("simulator version < 2 has no volumetric lying subject; skipped", flush=True)
        return []
    pose = load_pose(CFG)
    rows = []
    mods = ("rgb",) if quick else ("rgb", "nir", "lowlight")
    dists = (2.0, 6.0) if quick else (2.0, 4.0, 6.0, 8.0)
    rates = (12, 15, 18, 22)
    k = 0
    for mod in mods:
        for d in dists:
            for _ in range(seeds):
                k += 1
                cell = {
                    "modality": mod,
                    "distance_m": d,
                    "breathing": f"steady:{rates[k % len(rates)]}",
                    "seed": 1300 + k,
                }
                path, truth = simulate_cell(cell)
                geo = truth["people"][0]
                row = dict(cell)
                row |= {
                    "orientation": geo.get("orientation"),
                    "head": geo.get("head"),
                    "cover": geo.get("cover"),
                    "truth_bpm": truth["expected_rr_bpm"],
                }
                row["frames"] = frame_passes(pose, path, truth)
                row["baseline"] = analyse(path, mod, BASELINE)
                row["default"] = analyse(path, mod)
                rows.append(row)
                print("video", row, flush=True)
    return rows


def upright(quick: bool) -> list[dict]:
    """Standing and seated subjects: the passes and the motion map must change nothing."""
    if simulator_version() < 2:
        return []
    cells = [("rgb", 2.0, "standing"), ("rgb", 6.0, "seated")]
    if not quick:
        cells += [("rgb", 6.0, "standing"), ("rgb", 2.0, "seated")]
        cells += [("nir", 4.0, "standing"), ("lowlight", 2.0, "seated")]
    rows = []
    for k, (mod, d, pose) in enumerate(cells):
        cell = {"modality": mod, "distance_m": d, "breathing": "steady:16", "seed": 1500 + k}
        path, truth = simulate_cell(cell | {"pose": pose})
        row = cell | {"pose": pose, "truth_bpm": truth["expected_rr_bpm"]}
        row["baseline"] = analyse(path, mod, BASELINE)
        row["default"] = analyse(path, mod)
        rows.append(row)
        print("upright", row, flush=True)
    return rows


def upright_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Standing and seated subjects (the same two settings)",
        "",
        table_row("video", "truth", "baseline", "default", "default pass", "ROI method"),
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        b, dft = r["baseline"], r["default"]
        lines.append(
            table_row(
                f"{r['modality']} {r['distance_m']:g} m {r['pose']}",
                f"{r['truth_bpm']:.1f}",
                f"{b['status']} {b['rr_bpm']}",
                f"{dft['status']} {dft['rr_bpm']}",
                dft["pass"],
                dft["roi_method"],
            )
        )
    return lines


# ----------------------------------------------------------------- 3. negative controls
def swayed(src: Path, dst: Path, amp_px: float = 1.0, bpm: float = 15.0) -> Path:
    """``src`` with every frame shifted vertically by amp·sin(2π·bpm/60·t).

    The shifted frames lose ``SWAY_CROP`` pixels on every side, so that no border the
    shift had to invent is left in the picture.
    """
    if dst.exists():
        return dst
    with av.open(str(src)) as c, av.open(str(dst), "w") as out:
        vin = c.streams.video[0]
        st = out.add_stream("libx264", rate=int(round(float(vin.average_rate))))
        k = SWAY_CROP
        st.width, st.height, st.pix_fmt = vin.width - 2 * k, vin.height - 2 * k, "yuv420p"
        for f in c.decode(vin):
            img = f.to_ndarray(format="rgb24")
            dy = amp_px * np.sin(2 * np.pi * bpm / 60 * float(f.time))
            m = np.float32([[1, 0, 0], [0, 1, dy]])
            img = cv2.warpAffine(
                img, m, (img.shape[1], img.shape[0]), borderMode=cv2.BORDER_REFLECT
            )
            img = np.ascontiguousarray(img[k:-k, k:-k])
            for p in st.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(p)
        for p in st.encode():
            out.mux(p)
    return dst


def empty_room(dst: Path, seed: int = 7) -> Path:
    """The simulator's indoor background with no one in it: noise, shake, light drift."""
    if dst.exists():
        return dst
    from rrmon.simulate.background import render_background
    from rrmon.simulate.cameras import camera_for
    from rrmon.simulate.motion import illumination_drift, platform_shake

    cam = camera_for(Modality.RGB).with_output(RESOLUTION, FPS)
    # aimed as at a person lying 4 m away (about 8° down from 0.84 m)
    bg = render_background(cam, 4.0, -0.2, outdoor=False, warm=False, seed=seed)
    base = (np.clip(bg.rgb, 0, 1) * 255).astype(np.float32)
    n = int(DURATION_S * FPS)
    t = np.arange(n) / FPS
    dx, dy = platform_shake(t, cam.focal_px, cam.quadruped, seed)
    light = illumination_drift(t, seed)
    rng = np.random.default_rng(seed)
    with av.open(str(dst), "w") as out:
        st = out.add_stream("libx264", rate=int(FPS))
        st.width, st.height, st.pix_fmt = RESOLUTION[0], RESOLUTION[1], "yuv420p"
        for i in range(n):
            m = np.float32([[1, 0, dx[i]], [0, 1, dy[i]]])
            img = cv2.warpAffine(base, m, RESOLUTION, borderMode=cv2.BORDER_REFLECT) * light[i]
            img = img + rng.normal(0, 2.0, img.shape)
            frame = np.clip(img, 0, 255).astype(np.uint8)
            for p in st.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                out.mux(p)
        for p in st.encode():
            out.mux(p)
    return dst


def controls(quick: bool) -> list[dict]:
    CACHE.mkdir(parents=True, exist_ok=True)
    rows = []
    cases = []
    room = empty_room(CACHE / f"empty_room_{DURATION_S:g}s.mp4")
    room_sway = swayed(room, CACHE / f"empty_room_sway_crop_{DURATION_S:g}s.mp4")
    cases += [("empty room", room, "rgb"), ("empty room, sway", room_sway, "rgb")]
    if simulator_version() >= 2:
        stills = [("rgb", 2.0)]
        if not quick:
            stills += [("rgb", 6.0), ("rgb", 8.0), ("nir", 4.0), ("nir", 8.0), ("lowlight", 2.0)]
        for mod, d in stills:
            cell = {
                "modality": mod,
                "distance_m": d,
                "breathing": f"steady:15+hold:1-{DURATION_S:g}",
                "seed": 1400,
            }
            still, _ = simulate_cell(cell)
            cases.append((f"still lying person, {mod} {d:g} m", still, mod))
            if (mod, d) in (("rgb", 2.0), ("nir", 8.0)):
                name = f"still_sway_crop_{mod}_{d:g}m_{DURATION_S:g}s.mp4"
                swaying = swayed(still, CACHE / name)
                cases.append((f"still lying person, sway, {mod} {d:g} m", swaying, mod))
    for label, path, mod in cases:
        row = {
            "case": label,
            "baseline": analyse(path, mod, BASELINE),
            "default": analyse(path, mod),
        }
        rows.append(row)
        print("control", row, flush=True)
    return rows


# ----------------------------------------------------------------- report
def pct(n: int, d: int) -> str:
    return f"{100 * n / d:.0f} % ({n}/{d})" if d else "–"


def table_row(*cells: object) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def found(r: dict, k: str) -> bool:
    return r[k]["roi_method"] is not None


def close(r: dict, k: str) -> bool:
    rr = r[k]["rr_bpm"]
    return rr is not None and abs(rr - r["truth_bpm"]) <= 1.0


def photo_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Rotated photographs (bus.jpg, zidane.jpg turned 90° and 270°, 960×540 at 2–8 m)",
        "",
        "A pass succeeds when it gives a chest ROI inside the person's box.",
        "",
        table_row("distance", *SINGLE, "runner (default passes)", "inferences", "runner time"),
        "|---|" + "---|" * (len(SINGLE) + 3),
    ]
    for d in sorted({r["distance_m"] for r in rows}):
        rs = [r for r in rows if r["distance_m"] == d]
        lines.append(
            table_row(
                f"{d:g} m",
                *(pct(sum(r[p] for r in rs), len(rs)) for p in SINGLE),
                pct(sum(r["runner"] for r in rs), len(rs)),
                f"{np.mean([r['inferences'] for r in rs]):.1f}",
                f"{np.mean([r['runner_s'] for r in rs]):.2f} s",
            )
        )
    return lines


def cells_of(rows: list[dict]):
    for mod in dict.fromkeys(r["modality"] for r in rows):
        for d in sorted({r["distance_m"] for r in rows if r["modality"] == mod}):
            yield mod, d, [r for r in rows if r["modality"] == mod and r["distance_m"] == d]


def video_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Simulated lying videos: each pass alone, three frames per video",
        "",
        "`upright, old rule`: the upright pass with the chest ROI rule before issue 13 "
        "(torsos narrower than 0.15 × their length rejected).",
        "",
        table_row("modality", "distance", "upright, old rule", *SINGLE),
        "|---|---|---|" + "---|" * len(SINGLE),
    ]
    for mod, d, rs in cells_of(rows):
        n = sum(r["frames"]["frames"] for r in rs)
        passes = ["upright_old_rule", *SINGLE]
        lines.append(
            table_row(mod, f"{d:g} m", *(pct(sum(r["frames"][p] for r in rs), n) for p in passes))
        )
    lines += [
        "",
        "## Simulated lying videos: whole analysis",
        "",
        "`baseline`: upright pass only, no motion map (`pose.passes: [upright]`, "
        "`pose.motion_map_s: 0`); `default`: the shipped settings. Found = a chest ROI "
        "(any method); ±1 = the session RR within 1 BPM of `expected_rr_bpm`.",
        "",
        table_row(
            "modality",
            "distance",
            "videos",
            "baseline found",
            "baseline ±1",
            "default found",
            "default ±1",
            "default failure stages",
            "pass / ROI method",
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for mod, d, rs in cells_of(rows):
        stages = sorted({r["default"]["failure_stage"] or "–" for r in rs})
        how = sorted({f"{r['default']['pass'] or '–'} / {r['default']['roi_method']}" for r in rs})
        n = len(rs)
        lines.append(
            table_row(
                mod,
                f"{d:g} m",
                n,
                pct(sum(found(r, "baseline") for r in rs), n),
                pct(sum(close(r, "baseline") for r in rs), n),
                pct(sum(found(r, "default") for r in rs), n),
                pct(sum(close(r, "default") for r in rs), n),
                ", ".join(stages),
                "; ".join(how),
            )
        )

    def per_detection(k: str) -> float:
        return float(np.mean([r[k]["inferences"] / max(1, r[k]["detections"]) for r in rows]))

    def pose_s(k: str) -> float:
        return float(np.mean([r[k]["pose_s"] or 0.0 for r in rows]))

    ratio = pose_s("default") / pose_s("baseline") if pose_s("baseline") else float("nan")
    lines += [
        "",
        f"Pose cost per video: {per_detection('baseline'):.2f} inferences per detection and "
        f"{pose_s('baseline'):.1f} s of pose time (baseline) vs {per_detection('default'):.2f} "
        f"and {pose_s('default'):.1f} s (default); ratio {ratio:.2f}.",
        "",
        "Per video:",
        "",
        table_row("video", "pose", "truth", "baseline", "default", "pass", "ROI", "conf.", "stage"),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        b, dft = r["baseline"], r["default"]
        lines.append(
            table_row(
                f"{r['modality']} {r['distance_m']:g} m s{r['seed']}",
                f"{r['orientation']}, head {r['head']}, {r['cover']}",
                f"{r['truth_bpm']:.1f}",
                f"{b['status']} {b['rr_bpm']}",
                f"{dft['status']} {dft['rr_bpm']}",
                dft["pass"],
                dft["roi_method"],
                dft["roi_confidence"],
                dft["failure_stage"],
            )
        )
    return lines


def control_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Negative controls (whole analysis; none may give a rate)",
        "",
        table_row("case", "baseline status, RR", "default status, RR", "default ROI method"),
        "|---|---|---|---|",
    ]
    for r in rows:
        b, dft = r["baseline"], r["default"]
        lines.append(
            table_row(
                r["case"],
                f"{b['status']}, {b['rr_bpm']}",
                f"{dft['status']}, {dft['rr_bpm']}",
                dft["roi_method"],
            )
        )
    return lines


def summarize(
    photo_rows: list[dict],
    video_rows: list[dict],
    upright_rows: list[dict],
    controls: list[dict],
    commit: str,
) -> str:
    lines = [
        "# Lying subjects: detection passes, chest band, motion map",
        "",
        f"Command: `python benchmarks/lying.py`; commit `{commit}`; {platform.machine()}, "
        f"{platform.system()}, Python {platform.python_version()}; pose model "
        f"`{load_pose(CFG).name}` on the CPU; simulator version {simulator_version()}; videos "
        f"{RESOLUTION[0]}×{RESOLUTION[1]} at {FPS:g} fps, {DURATION_S:g} s.",
        "",
        *photo_section(photo_rows),
        "",
    ]
    if video_rows:
        lines += [*video_section(video_rows), ""]
    if upright_rows:
        lines += [*upright_section(upright_rows), ""]
    lines += control_section(controls)
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a handful of cases (smoke test)")
    ap.add_argument("--seeds", type=int, default=2, help="videos per modality × distance")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "lying.md")
    args = ap.parse_args()
    commit = commit_id()
    photo_rows = photos(args.quick)
    video_rows = videos(args.quick, args.seeds)
    upright_rows = upright(args.quick)
    control_rows = controls(args.quick)
    text = summarize(photo_rows, video_rows, upright_rows, control_rows, commit)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    rows = {"photos": photo_rows, "videos": video_rows, "upright": upright_rows}
    rows["controls"] = control_rows
    args.out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print(text)


if __name__ == "__main__":
    sys.exit(main())
