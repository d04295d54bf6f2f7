"""Scenarios: one recording session of the paper's protocol, rendered with its truth.

A ``Scenario`` holds everything that defines a session (camera, distance, pose,
breathing, light, seed, and possibly more people: ``others``). ``simulate`` renders
it to an H.264 MP4 and writes the ground truth next to it (``OUT.json``);
``simulate_multi`` renders the same scene, breathing and platform motion for several
cameras of one robot at once (a synchronised SPOT RGB + NIR + thermal recording).

Both files are written under temporary names beside their targets and renamed into
place together at the end (the old sidecar is removed first, an interrupt is held
off during the renames), so an interrupted run leaves any earlier pair intact and
no partial file; an output may never be one of the scenario's inputs.

Sidecar (``OUT.json``), all coordinates in frame pixels (x0, y0, x1, y1 exclusive):

* ``generator`` ("rrmon simulate"), ``simulator_version``, ``video``, ``scenario``
  (every field), ``camera``, ``frames``, ``duration_s``, ``render_s``;
* the primary subject, for single-subject readers: ``expected_rr_bpm``, ``truth``
  (``breathing``, ``expected_rr_bpm``, per-second ``rate_bpm`` and ``phase`` —
  ``hold`` seconds have rate 0 — and ``max_rise_mm``), ``geometry`` (``torso_box``,
  ``chest_box``, ``box``, ``keypoints``, ``px_per_mm``, ``pose``, ``orientation``...);
* ``people``: every person, primary first (``id`` 0, ``primary: true``), each
  ``{id, primary, pose, orientation, head, cover, yaw_deg, distance_m, offset_x,
  subject, box, torso_box, chest_box, keypoints, keypoints_visible, px_per_mm,
  shoulder_hip_px, breathing, truth: {breathing, expected_rr_bpm, rate_bpm, phase,
  max_rise_mm}, motion: {heart_bpm, cardiac_mm, sway_rms_mm}}``;
* ``light``: environment, lux, mean noise σ, exposure, per-second brightness;
* ``robot_motion`` (with ``Scenario.robot`` other than ``none``): the kind, platform,
  its figures (``rrmon.simulate.robot.Gait``) and the per-frame truth ``frames``
  (``dx_px``, ``dy_px``, ``rotation_deg``, ``scale`` against the first frame,
  ``distance_m``, ``moving``, and for a sidestep ``subject_dx_px``, the people's shift
  against the scene's); the geometry above is that of the rendered still view,
  which frame *i* shows moved by its motion: for an approach, the view where it ends
  (``approach_to_m``; the frames before are that view zoomed out by ``distance_m(t)``).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.outputs.atomic import file_mode
from rrmon.simulate import breathing as breathing_mod
from rrmon.simulate.background import ROOMS, render_background
from rrmon.simulate.cameras import Camera, camera_for, platform_for
from rrmon.simulate.crowd import layout
from rrmon.simulate.encode import CRF, H264Writer
from rrmon.simulate.lying import LyingPose
from rrmon.simulate.motion import exposed_shake, illumination_drift
from rrmon.simulate.person import L_HIP, L_SHOULDER, R_HIP, R_SHOULDER, Subject, load_subject
from rrmon.simulate.physiology import BodyMotion, body_motion
from rrmon.simulate.pulse import pulse_map, pulses_for, truth_doc, with_heart
from rrmon.simulate.render import Renderer
from rrmon.simulate.robot import CameraPath, RobotMotion, camera_path, gait_of
from rrmon.simulate.scene import Placement, place
from rrmon.simulate.sensors import ENVIRONMENTS, light_track, sensor_layers
from rrmon.simulate.spec import PersonSpec, Scenario
from rrmon.workers import held_signals

SIMULATOR_VERSION = 3  # 2: volumetric lying bodies, physiology, photon noise, people; 3: output
# tables quantised after the noise (a light drift no longer steps)


@lru_cache(maxsize=4)
def _subject(person: str | None) -> Subject:
    return load_subject(person)


def _sidecar_path(video: Path) -> Path:
    return video.with_suffix(".json")


def _person_seed(seed: int, k: int) -> int:
    """Seed of person ``k``'s breathing: the scenario's for the primary subject."""
    return seed if k == 0 else int(np.random.SeedSequence([seed, 91, k]).generate_state(1)[0])


def breathing_for(scenario: Scenario) -> list[breathing_mod.Breathing]:
    """Each person's breathing waveform, primary first."""
    return [
        breathing_mod.parse(p.breathing, scenario.duration_s, _person_seed(scenario.seed, k))
        for k, p in enumerate(scenario.people())
    ]


@dataclass(frozen=True, slots=True)
class _Actor:
    """One person of the scene as rendered."""

    spec: PersonSpec
    subject: Subject
    placement: Placement
    breath: breathing_mod.Breathing
    motion: BodyMotion
    offset_x: float


def _lying_pose(scenario: Scenario, spec: PersonSpec, k: int) -> LyingPose | None:
    if spec.pose != "lying":
        return None
    rng = np.random.default_rng([scenario.seed, 62] if k == 0 else [scenario.seed, 62, k])
    return LyingPose.drawn(rng, spec.orientation, spec.head, spec.cover)


def _cast(
    scenario: Scenario, camera: Camera, breaths: list[breathing_mod.Breathing]
) -> list[_Actor]:
    """Place everyone: the primary subject aims the camera, the others are laid out."""
    specs = scenario.people()
    subjects = [_subject(s.person) for s in specs]
    poses = [_lying_pose(scenario, s, k) for k, s in enumerate(specs)]

    def put(k: int, offset: float, pitch: float | None) -> Placement:
        seed = scenario.seed if k == 0 else scenario.seed * 31 + k
        return place(
            subjects[k], camera, specs[k].distance_m, specs[k].pose, offset,
            lying=poses[k], pitch_rad=pitch, seed=seed,
        )  # fmt: skip

    if len(specs) == 1:
        offsets = [float(np.random.default_rng([scenario.seed, 5]).uniform(-0.06, 0.06))]
        placements = [put(0, offsets[0], None)]
    else:
        first = put(0, 0.0, None)
        pitch = first.pitch_rad
        trial = [first] + [put(k, 0.0, pitch) for k in range(1, len(specs))]
        w = camera.width
        extents = []
        for p in trial:
            x0, _, x1, _ = p.person_box
            cx = p.torso_centre[0]
            extents.append(((cx - x0) / w, (x1 - cx) / w))
        fixed = [s.offset_x for s in specs]
        offsets = layout(extents, fixed, np.random.default_rng([scenario.seed, 82]))
        placements = [put(0, offsets[0], None)] + [
            put(k, offsets[k], pitch) for k in range(1, len(specs))
        ]
    actors = []
    for k, (spec, subject, placement, breath) in enumerate(
        zip(specs, subjects, placements, breaths, strict=True)
    ):
        rng = np.random.default_rng([scenario.seed, 71] if k == 0 else [scenario.seed, 71, k])
        motion = body_motion(scenario.duration_s, spec.pose, rng, scenario.sway)
        actors.append(_Actor(spec, subject, placement, breath, motion, offsets[k]))
    return actors


def _box(box: tuple[int, int, int, int]) -> list[int]:
    return [int(v) for v in box]


def _person_doc(k: int, actor: _Actor) -> dict[str, Any]:
    p, b, m = actor.placement, actor.breath, actor.motion
    kp = p.keypoints
    shoulder = kp[[L_SHOULDER, R_SHOULDER]].mean(axis=0)
    hip = kp[[L_HIP, R_HIP]].mean(axis=0)
    lying = p.lying
    return {
        "id": k,
        "primary": k == 0,
        "pose": p.pose,
        "orientation": p.orientation,
        "head": lying.head if lying else None,
        "cover": lying.cover if lying else None,
        "yaw_deg": round(lying.yaw_deg, 2) if lying else None,
        "distance_m": p.distance_m,
        "offset_x": round(actor.offset_x, 4),
        "subject": actor.subject.source,
        "box": _box(p.person_box),
        "torso_box": _box(p.torso_box),
        "chest_box": _box(p.box(0.5)),
        "keypoints": [[round(float(x), 2), round(float(y), 2)] for x, y in kp],
        "keypoints_visible": (
            [bool(v) for v in p.visible] if p.visible is not None else [True] * len(kp)
        ),
        "px_per_mm": round(p.px_per_mm, 5),
        "shoulder_hip_px": round(float(np.linalg.norm(hip - shoulder)), 3),
        "breathing": b.spec or actor.spec.breathing,
        "truth": _truth(b, actor.spec.breathing),
        "motion": {
            "heart_bpm": round(m.heart_bpm, 2),
            "cardiac_mm": round(m.cardiac_amplitude_mm, 3),
            "sway_rms_mm": [round(v, 3) for v in m.sway_rms_mm],
        },
    }


def _truth(b: breathing_mod.Breathing, spec: str) -> dict[str, Any]:
    return {
        "breathing": b.spec or spec,
        "expected_rr_bpm": round(b.expected_rr_bpm, 3),
        "rate_bpm": [float(r) for r in b.rate_bpm],
        "phase": list(b.phase),
        "max_rise_mm": round(float(b.rise_mm.max()), 3),
    }


def _render(
    scenario: Scenario,
    camera: Camera,
    out: Path,
    breaths: list[breathing_mod.Breathing],
    writer_path: Path | None = None,
) -> dict[str, Any]:
    """Render one camera's video of ``scenario`` (into ``writer_path``, default ``out``)
    and return its sidecar document."""
    started = time.perf_counter()
    env = ENVIRONMENTS[scenario.environment]
    # an approach is rendered where it ends and zoomed out before (rrmon.simulate.robot)
    shown = scenario if scenario.robot.kind != "approach" else replace(
        scenario, distance_m=scenario.robot.approach_to_m
    )  # fmt: skip
    actors = _cast(shown, camera, breaths)
    pulses = pulses_for(scenario.heart_rate, scenario.duration_s, scenario.seed, len(actors))
    if pulses is not None:  # one heart: the chest's cardiac motion beats with the pulse
        hearts = zip(actors, pulses, strict=True)
        actors = [replace(a, motion=with_heart(a.motion, p)) for a, p in hearts]
    primary = actors[0]
    far = max(a.placement.distance_m for a in actors)
    var = scenario.variation
    room = ROOMS[var.room] if var is not None and var.room is not None else None
    background = render_background(
        camera, far, primary.placement.pitch_rad, env.outdoor, env.daylight, scenario.seed, room
    )
    order = sorted(range(len(actors)), key=lambda k: -actors[k].placement.distance_m)
    drawn = [actors[k] for k in order]
    placed = [a.placement for a in drawn]
    if var is not None:
        placed = var.dress(placed, camera, scenario.seed)
    layers = sensor_layers(camera, placed, background, env, scenario.seed)
    if var is not None:
        layers = var.layers(layers, camera, scenario.seed)
    n = max(1, int(round(scenario.duration_s * camera.fps)))
    times = np.arange(n) / camera.fps
    gain, noise, exposure = light_track(
        camera, env, times, scenario.lights_off_at, primary.placement.distance_m, layers.gain
    )
    gain = gain * illumination_drift(times, scenario.seed)
    shake = scenario.vibration * exposed_shake(
        times, exposure, camera.focal_px, camera.quadruped, scenario.seed
    )
    path = camera_path(
        scenario.robot, camera.platform, times, camera.focal_px, scenario.distance_m, scenario.seed
    )
    rises, sways, reach = [], [], []
    for a in drawn:
        cardiac, sway_x, sway_y = a.motion.at(times)
        rise = a.breath.at(times) + cardiac
        px_mm = camera.focal_px / a.placement.distance_m * 1e-3
        sway = np.stack([sway_x * px_mm, -sway_y * px_mm], axis=1)
        if path.subject_dx is not None:  # parallax: the people against the scene's motion
            sway[:, 0] += path.subject_dx
        flow_max = float(np.abs(a.placement.flow).max()) if a.placement.flow is not None else 0.0
        per_mm = max(a.placement.px_per_mm, flow_max) * 1.5
        rises.append(rise)
        sways.append(sway)
        reach.append(float(np.abs(rise).max()) * per_mm + float(np.abs(sway).max()) + 1.0)
    zoom = shown.distance_m / scenario.distance_m  # the rendered view against the first
    warps = (
        None if scenario.robot.kind == "none" else _warps(path, zoom, camera.width, camera.height)
    )
    maps, beats = None, None
    if pulses is not None:
        drawn_pulses = [pulses[k] for k in order]
        maps = [
            pulse_map(img, p, camera.modality, q.green_ptp)
            for (img, _), p, q in zip(layers.people, placed, drawn_pulses, strict=True)
        ]
        beats = [q.at(times) for q in drawn_pulses]
    renderer = Renderer(camera, placed, layers, scenario.seed, reach, maps)
    target = writer_path or out
    target.parent.mkdir(parents=True, exist_ok=True)
    brightness = np.empty(n)
    h = camera.height
    crf = var.crf if var is not None and var.crf is not None else CRF
    with H264Writer(target, camera.width, camera.height, camera.fps, crf=crf) as writer:
        for i in range(n):
            buf = renderer.render(
                [float(r[i]) for r in rises],
                [(float(s[i, 0]), float(s[i, 1])) for s in sways],
                shake[i],
                float(gain[i]),
                float(noise[i]),
                None if warps is None else warps[i],
                None if beats is None else [float(b[i]) for b in beats],
            )
            if i % max(1, int(camera.fps)) == 0 or i == n - 1:
                brightness[i] = (float(buf[:h].mean()) - 16.0) * 255.0 / 219.0
            else:
                brightness[i] = np.nan
            writer.write(buf)
    elapsed = time.perf_counter() - started
    people = [_person_doc(k, a) for k, a in enumerate(actors)]
    if pulses is not None:
        for k, (doc, q) in enumerate(zip(people, pulses, strict=True)):
            spec = scenario.heart_rate if k == 0 else "drawn"
            doc["pulse"] = truth_doc(q, spec, scenario.duration_s)  # type: ignore[arg-type]
    me = people[0]
    seconds = np.arange(primary.breath.rate_bpm.size)
    per_second_b = [
        round(float(np.nanmean(brightness[(times >= s) & (times < s + 1)])), 2)
        if np.any(~np.isnan(brightness[(times >= s) & (times < s + 1)]))
        else None
        for s in seconds
    ]
    scenario_doc = asdict(scenario)
    scenario_doc["others"] = [asdict(o) for o in scenario.others]
    if scenario.heart_rate is None:  # a sidecar without a pulse stays as it was
        scenario_doc.pop("heart_rate")
    doc = {
        "generator": "rrmon simulate",
        "simulator_version": SIMULATOR_VERSION,
        "video": out.name,
        "scenario": {
            **scenario_doc,
            "modality": camera.modality.value,
            "camera": camera.name,
            "resolution": [camera.width, camera.height],
            "fps": camera.fps,
        },
        "camera": {
            "name": camera.name,
            "platform": camera.platform,
            "modality": camera.modality.value,
            "width": camera.width,
            "height": camera.height,
            "fps": camera.fps,
            "hfov_deg": camera.hfov_deg,
            "focal_px": round(camera.focal_px, 3),
            "mount_height_m": camera.mount_height_m,
            "detector": list(camera.detector) if camera.detector else None,
        },
        "frames": n,
        "duration_s": n / camera.fps,
        "expected_rr_bpm": me["truth"]["expected_rr_bpm"],
        "truth": me["truth"],
        "geometry": {
            "subject": me["subject"],
            "pose": me["pose"],
            "orientation": me["orientation"],
            "box": me["box"],
            "torso_box": me["torso_box"],
            "chest_box": me["chest_box"],
            "field_box": _box(renderer.regions[order.index(0)]),
            "keypoints": me["keypoints"],
            "keypoints_visible": me["keypoints_visible"],
            "px_per_mm": me["px_per_mm"],
            "shoulder_hip_px": me["shoulder_hip_px"],
            "pitch_deg": round(float(np.degrees(primary.placement.pitch_rad)), 3),
        },
        "people": people,
        "light": {
            "environment": env.name,
            "lux": env.lux,
            "noise_sigma": round(layers.noise, 3),
            "exposure_s": round(float(np.mean(exposure)), 5),
            "brightness_per_second": per_second_b,
        },
        "render_s": round(elapsed, 3),
    }
    if warps is not None:
        doc["robot_motion"] = _robot_doc(scenario.robot, camera, path, scenario.seed)
    if pulses is not None:
        doc["pulse"] = me["pulse"]
    return doc


def _warps(path: CameraPath, zoom: float, width: int, height: int) -> np.ndarray:
    """(n, 2, 3) similarity of each frame about the image centre (rendered view → frame);
    ``zoom`` is the rendered view's scale against the first frame's."""
    c = ((width - 1) / 2.0, (height - 1) / 2.0)
    th = np.radians(path.rotation_deg)
    scale = path.scale * zoom
    a, b = scale * np.cos(th), scale * np.sin(th)
    tx = c[0] + path.dx - a * c[0] + b * c[1]
    ty = c[1] + path.dy - b * c[0] - a * c[1]
    # a rolling shutter: row y was read (y - c) / (height - 1) of a read-out after the
    # centre row, and the view had moved on by that share of readout_d
    kx = np.zeros_like(a) if path.readout_dx is None else path.readout_dx / max(height - 1, 1)
    ky = np.zeros_like(a) if path.readout_dy is None else path.readout_dy / max(height - 1, 1)
    return np.stack(
        [np.stack([a, -b + kx, tx - kx * c[1]], 1), np.stack([b, a + ky, ty - ky * c[1]], 1)], 1
    )


def _robot_doc(robot: RobotMotion, camera: Camera, path: CameraPath, seed: int) -> dict[str, Any]:
    return {
        **asdict(robot),
        "platform": camera.platform,
        "figures": asdict(gait_of(robot, camera.platform, seed)),
        "frames": path.to_dict(),
    }


@contextmanager
def _output_pair(video: Path) -> Iterator[tuple[Path, Path]]:
    """Temporary paths for ``video`` and its sidecar; both renamed into place on success.

    The previous sidecar is removed before the new video takes its name, so no
    instant pairs an old sidecar with a new video; on failure the temporaries go and
    the previous pair stays as it was.
    """
    video.parent.mkdir(parents=True, exist_ok=True)
    side = _sidecar_path(video)
    temps = []
    try:
        for suffix in (".mp4", ".json"):
            # a stop signal between mkstemp and the append would leave a temporary nobody
            # removes: it waits until the name is kept for the clean-up below
            with held_signals():
                fd, tmp = tempfile.mkstemp(
                    prefix=f".{video.stem}.", suffix=suffix, dir=video.parent
                )
                temps.append(Path(tmp))
            try:
                os.fchmod(fd, file_mode())  # the umask's mode, not mkstemp's 0600
            finally:
                os.close(fd)
        yield temps[0], temps[1]
        with held_signals():
            side.unlink(missing_ok=True)
            os.replace(temps[0], video)
            os.replace(temps[1], side)
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(doc, indent=1))
        fh.flush()
        os.fsync(fh.fileno())


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_outputs(scenario: Scenario, outputs: list[Path]) -> None:
    """Raise ``UsageError`` when an output path names one of the scenario's inputs."""
    for out in outputs:
        for what, path in scenario.inputs():
            if _same_file(out, path):
                raise UsageError(f"{out}: the output would overwrite an input ({what} {path})")


def simulate(scenario: Scenario, out: str | Path) -> dict[str, Any]:
    """Render ``scenario`` to the MP4 ``out`` and its truth to ``out`` with ``.json``.

    Returns the sidecar document (see the module docstring).
    """
    scenario = scenario.validated()
    out = Path(out)
    if out.suffix.lower() == ".json":
        raise UsageError(f"{out}: the video and its .json truth would be the same file")
    check_outputs(scenario, [out, _sidecar_path(out)])
    breaths = breathing_for(scenario)
    with _output_pair(out) as (tmp_video, tmp_side):
        doc = _render(scenario, scenario.resolved_camera(), out, breaths, tmp_video)
        _write_json(tmp_side, doc)
    return doc


def simulate_multi(
    scenario: Scenario, modalities: list[Modality] | list[str], out_dir: str | Path
) -> dict[Modality, Path]:
    """Render the same scene for several modalities of one robot into ``out_dir``.

    The cameras are those of the first platform carrying all ``modalities`` (SPOT for
    RGB + NIR + thermal); subject, geometry, breathing, platform motion and light are
    shared; ``scenario.resolution``/``fps`` override every camera. Files are named
    ``<modality>.mp4`` with ``<modality>.json`` truth.
    """
    mods = [Modality(m) for m in modalities]
    if not mods or len(set(mods)) != len(mods):
        raise UsageError("--modalities needs distinct modalities, e.g. rgb,nir,thermal")
    if scenario.camera is not None:
        raise UsageError("--camera cannot be combined with several modalities")
    try:
        platform = platform_for(mods)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    base = replace(scenario, modality=mods[0]).validated()
    out_dir = Path(out_dir)
    paths = {mod: out_dir / f"{mod.value}.mp4" for mod in mods}
    check_outputs(base, [q for p in paths.values() for q in (p, _sidecar_path(p))])
    breaths = breathing_for(base)
    for mod in mods:
        cam = camera_for(mod, platform)
        one = replace(base, modality=mod, camera=cam.name).validated()
        path = paths[mod]
        with _output_pair(path) as (tmp_video, tmp_side):
            doc = _render(one, one.resolved_camera(), path, breaths, tmp_video)
            doc["synchronised_with"] = [f"{m.value}.mp4" for m in mods if m != mod]
            _write_json(tmp_side, doc)
    return paths


def make_test_video(
    path: str | Path,
    rate_bpm: float = 15.0,
    duration_s: float = 20.0,
    resolution: tuple[int, int] = (640, 360),
    fps: float = 15.0,
    breathing: str | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """A small, fast video for tests: steady breathing at ``rate_bpm`` unless
    ``breathing`` says otherwise; returns the sidecar truth.

    ``overrides`` are further ``Scenario`` fields (``modality``, ``distance_m``,
    ``pose``, ``environment``, ``seed``, ``others``, ...).
    """
    spec = breathing if breathing is not None else f"steady:{rate_bpm:g}"
    scenario = Scenario(
        breathing=spec, duration_s=duration_s, resolution=resolution, fps=fps, **overrides
    )
    return simulate(scenario, path)
