"""Scenarios: one recording session of the paper's protocol, rendered with its truth.

A ``Scenario`` holds everything that defines a session (camera, distance, pose,
breathing, light, seed). ``simulate`` renders it to an H.264 MP4 and writes the
ground truth next to it (``OUT.json``); ``simulate_multi`` renders the same scene,
breathing and platform motion for several cameras of one robot at once (a
synchronised SPOT RGB + NIR + thermal recording, for instance).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from rrmon.config import Modality
from rrmon.errors import UsageError
from rrmon.simulate import breathing as breathing_mod
from rrmon.simulate.background import render_background
from rrmon.simulate.cameras import CAMERAS, Camera, camera_for, platform_for
from rrmon.simulate.encode import H264Writer
from rrmon.simulate.motion import illumination_drift, platform_shake
from rrmon.simulate.person import L_HIP, L_SHOULDER, R_HIP, R_SHOULDER, Subject, load_subject
from rrmon.simulate.render import Renderer
from rrmon.simulate.scene import POSES, place
from rrmon.simulate.sensors import ENVIRONMENTS, light_track, sensor_layers

DISTANCE_RANGE_M = (2.0, 8.0)


@dataclass(frozen=True, slots=True)
class Scenario:
    """One simulated session; ``None`` fields take the camera's or modality's default.

    Attributes
    ----------
    modality, camera:
        Sensing modality and a camera name of ``rrmon.simulate.cameras.CAMERAS``
        (default: the modality's camera on SPOT, or Vision 60 for low-light).
    resolution, fps:
        Output size (width, height) and frame rate overriding the camera's.
    distance_m, pose:
        Robot-to-subject distance (2–8 m) and ``standing``/``seated``/``lying``.
    breathing:
        ``paper``, ``steady:RATE`` or ``file:CSV`` (see ``rrmon.simulate.breathing``).
    duration_s, seed:
        Length in seconds; seed of every random choice (same seed, same frames).
    environment:
        ``indoor-lit``, ``indoor-dark``, ``outdoor-lit`` or ``outdoor-dark``.
    person:
        Photograph of the subject (default: the bundled ``bus.jpg``).
    lights_off_at:
        Time in seconds at which the scene's light goes off, or ``None``.
    """

    modality: Modality = Modality.RGB
    camera: str | None = None
    resolution: tuple[int, int] | None = None
    fps: float | None = None
    distance_m: float = 2.0
    pose: str = "standing"
    breathing: str = "paper"
    duration_s: float = 70.0
    seed: int = 0
    environment: str = "indoor-lit"
    person: str | None = None
    lights_off_at: float | None = None

    def validated(self) -> Scenario:
        """This scenario, checked; raises ``UsageError`` with a message for a person."""
        lo, hi = DISTANCE_RANGE_M
        if not lo <= self.distance_m <= hi:
            raise UsageError(f"--distance must be {lo:g}–{hi:g} m, got {self.distance_m:g}")
        if self.pose not in POSES:
            raise UsageError(f"--pose must be one of {', '.join(POSES)}, got {self.pose!r}")
        if self.environment not in ENVIRONMENTS:
            raise UsageError(
                f"--environment must be one of {', '.join(ENVIRONMENTS)}, got {self.environment!r}"
            )
        if not 1.0 <= self.duration_s <= 3600.0:
            raise UsageError(f"--duration must be 1–3600 s, got {self.duration_s:g}")
        if self.fps is not None and not 1.0 <= self.fps <= 120.0:
            raise UsageError(f"--fps must be 1–120, got {self.fps:g}")
        if self.resolution is not None:
            w, h = self.resolution
            if w % 2 or h % 2 or not (32 <= w <= 4096 and 32 <= h <= 4096):
                raise UsageError(f"--resolution must be even, 32–4096 pixels, got {w}x{h}")
        if self.camera is not None:
            if self.camera not in CAMERAS:
                raise UsageError(
                    f"unknown camera {self.camera!r}; choose one of {', '.join(CAMERAS)}"
                )
            if CAMERAS[self.camera].modality != self.modality:
                raise UsageError(
                    f"camera {self.camera} is {CAMERAS[self.camera].modality.value}, "
                    f"not {self.modality.value}"
                )
        if self.lights_off_at is not None:
            env = ENVIRONMENTS[self.environment]
            if env.lights_off == env.name:
                raise UsageError(f"--lights-off-at needs a lit environment, not {env.name}")
            if not 0.0 <= self.lights_off_at <= self.duration_s:
                raise UsageError("--lights-off-at must fall inside the duration")
        return self

    def resolved_camera(self) -> Camera:
        """The camera this scenario records with, after the size and rate overrides."""
        cam = CAMERAS[self.camera] if self.camera else camera_for(self.modality)
        return cam.with_output(self.resolution, self.fps)


@lru_cache(maxsize=4)
def _subject(person: str | None) -> Subject:
    return load_subject(person)


def _sidecar_path(video: Path) -> Path:
    return video.with_suffix(".json")


def _render(
    scenario: Scenario, camera: Camera, out: Path, breath: breathing_mod.Breathing
) -> dict[str, Any]:
    """Render one camera's video of ``scenario`` and return its sidecar document."""
    started = time.perf_counter()
    subject = _subject(scenario.person)
    env = ENVIRONMENTS[scenario.environment]
    offset = float(np.random.default_rng([scenario.seed, 5]).uniform(-0.06, 0.06))
    placement = place(subject, camera, scenario.distance_m, scenario.pose, offset)
    background = render_background(
        camera,
        scenario.distance_m,
        placement.pitch_rad,
        env.outdoor,
        env.daylight,
        scenario.seed,
    )
    layers = sensor_layers(camera, placement, background, env, scenario.distance_m, scenario.seed)
    n = max(1, int(round(scenario.duration_s * camera.fps)))
    times = np.arange(n) / camera.fps
    rise = breath.at(times)
    shake_x, shake_y = platform_shake(times, camera.focal_px, camera.quadruped, scenario.seed)
    gain, noise = light_track(camera, env, times, scenario.lights_off_at, scenario.distance_m)
    gain = gain * illumination_drift(times, scenario.seed)
    renderer = Renderer(camera, placement, layers, scenario.seed, float(rise.max()))
    out.parent.mkdir(parents=True, exist_ok=True)
    brightness = np.empty(n)
    h = camera.height
    with H264Writer(out, camera.width, camera.height, camera.fps) as writer:
        for i in range(n):
            buf = renderer.render(
                float(rise[i]),
                (float(shake_x[i]), float(shake_y[i])),
                float(gain[i]),
                float(noise[i]),
            )
            if i % max(1, int(camera.fps)) == 0 or i == n - 1:
                brightness[i] = (float(buf[:h].mean()) - 16.0) * 255.0 / 219.0
            else:
                brightness[i] = np.nan
            writer.write(buf)
    elapsed = time.perf_counter() - started
    kp = placement.keypoints
    shoulder = kp[[L_SHOULDER, R_SHOULDER]].mean(axis=0)
    hip = kp[[L_HIP, R_HIP]].mean(axis=0)
    seconds = np.arange(breath.rate_bpm.size)
    per_second_b = [
        round(float(np.nanmean(brightness[(times >= s) & (times < s + 1)])), 2)
        if np.any(~np.isnan(brightness[(times >= s) & (times < s + 1)]))
        else None
        for s in seconds
    ]
    return {
        "generator": "rrmon simulate",
        "video": out.name,
        "scenario": {
            **asdict(scenario),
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
        "expected_rr_bpm": round(breath.expected_rr_bpm, 3),
        "truth": {
            "breathing": breath.spec,
            "expected_rr_bpm": round(breath.expected_rr_bpm, 3),
            "rate_bpm": [float(r) for r in breath.rate_bpm],
            "phase": list(breath.phase),
            "max_rise_mm": round(float(rise.max()), 3),
        },
        "geometry": {
            "subject": subject.source,
            "torso_box": list(placement.torso_box),
            "chest_box": list(placement.box(0.5)),
            "field_box": list(renderer.region),
            "keypoints": [[round(float(x), 2), round(float(y), 2)] for x, y in kp],
            "px_per_mm": round(placement.px_per_mm, 5),
            "shoulder_hip_px": round(float(np.linalg.norm(hip - shoulder)), 3),
            "pitch_deg": round(float(np.degrees(placement.pitch_rad)), 3),
        },
        "light": {
            "environment": env.name,
            "lux": env.lux,
            "noise_sigma": round(layers.noise, 3),
            "brightness_per_second": per_second_b,
        },
        "render_s": round(elapsed, 3),
    }


def _write_sidecar(video: Path, doc: dict[str, Any]) -> None:
    path = _sidecar_path(video)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)


def simulate(scenario: Scenario, out: str | Path) -> dict[str, Any]:
    """Render ``scenario`` to the MP4 ``out`` and its truth to ``out`` with ``.json``.

    Returns the sidecar document (see the module docstring of ``rrmon.simulate``).
    """
    scenario = scenario.validated()
    out = Path(out)
    breath = breathing_mod.parse(scenario.breathing, scenario.duration_s, scenario.seed)
    doc = _render(scenario, scenario.resolved_camera(), out, breath)
    _write_sidecar(out, doc)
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
    breath = breathing_mod.parse(base.breathing, base.duration_s, base.seed)
    out_dir = Path(out_dir)
    paths: dict[Modality, Path] = {}
    for mod in mods:
        cam = camera_for(mod, platform)
        one = replace(base, modality=mod, camera=cam.name).validated()
        path = out_dir / f"{mod.value}.mp4"
        doc = _render(one, one.resolved_camera(), path, breath)
        doc["synchronised_with"] = [f"{m.value}.mp4" for m in mods if m != mod]
        _write_sidecar(path, doc)
        paths[mod] = path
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
    ``pose``, ``environment``, ``seed``, ...).
    """
    spec = breathing if breathing is not None else f"steady:{rate_bpm:g}"
    scenario = Scenario(
        breathing=spec, duration_s=duration_s, resolution=resolution, fps=fps, **overrides
    )
    return simulate(scenario, path)
