"""A plausible background behind the subject, in the same layout for every camera.

Indoors: a painted wall 3 m behind the subject with a door and a notice board, over
a tiled floor. Outdoors: paving, a building front 25 m away and sky. Each pixel gets
a colour (0–1), a depth (metres, for the NIR illuminator's inverse-square fall-off)
and a temperature (°C, for the thermal camera). The layout is drawn in world
coordinates from the seed, so several cameras of one robot see the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rrmon.simulate.cameras import Camera

WALL_BEHIND_M = 3.0
BUILDING_M = 25.0
SKY_M = 1000.0


@dataclass(frozen=True, slots=True)
class Room:
    """A room's look, overriding the seed's (``rrmon.simulate.randomize``).

    ``wall`` and ``floor`` colours (0–1; outdoors the facade and the paving),
    ``pattern`` of the wall (``plain``, ``brick``, ``stripes``, ``panels``), ``texture``
    the amplitude of its fine texture (the default room's is 0.03) and ``tile_m`` the
    floor tiles' size.
    """

    wall: tuple[float, float, float]
    floor: tuple[float, float, float]
    pattern: str = "plain"
    texture: float = 0.03
    tile_m: float = 0.6


ROOMS: dict[str, Room] = {
    "plaster": Room((0.86, 0.82, 0.7), (0.5, 0.42, 0.34), "plain", 0.05, 0.4),
    "blue-brick": Room((0.5, 0.58, 0.66), (0.4, 0.4, 0.42), "brick", 0.06, 0.5),
    "green-stripes": Room((0.55, 0.68, 0.5), (0.62, 0.6, 0.55), "stripes", 0.02, 0.3),
    "white-panels": Room((0.92, 0.92, 0.9), (0.3, 0.3, 0.32), "panels", 0.015, 0.8),
    "red-brick": Room((0.62, 0.32, 0.24), (0.55, 0.52, 0.48), "brick", 0.08, 0.6),
    "concrete": Room((0.6, 0.6, 0.58), (0.45, 0.45, 0.44), "plain", 0.12, 1.0),
}


def _wall_pattern(pattern: str, world_x: np.ndarray, world_h: np.ndarray) -> np.ndarray:
    """Relative brightness (1 = wall colour) of a wall pattern in world metres."""
    if pattern == "brick":
        row = np.floor(world_h / 0.075)
        x = world_x + 0.11 * np.mod(row, 2)
        joint = (np.mod(world_h, 0.075) < 0.012) | (np.mod(x, 0.22) < 0.012)
        return np.where(joint, 0.7, 1.0).astype(np.float32)
    if pattern == "stripes":
        return np.where(np.mod(world_x, 0.16) < 0.08, 0.85, 1.0).astype(np.float32)
    if pattern == "panels":
        seam = (np.mod(world_x, 1.2) < 0.02) | (np.abs(world_h - 1.0) < 0.015)
        return np.where(seam, 0.8, 1.0).astype(np.float32)
    return np.ones_like(world_x, np.float32)


@dataclass(frozen=True, slots=True)
class Background:
    """H×W×3 float32 colour (0–1), H×W depth in metres, H×W temperature in °C."""

    rgb: np.ndarray
    depth: np.ndarray
    temperature: np.ndarray


def _texture(rng: np.random.Generator, shape: tuple[int, int], scale_px: float) -> np.ndarray:
    """Smooth zero-mean unit-ish noise with a correlation length of ``scale_px``."""
    h, w = shape
    sh, sw = max(2, int(h / scale_px) + 2), max(2, int(w / scale_px) + 2)
    coarse = rng.standard_normal((sh, sw)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def render_background(
    camera: Camera,
    distance_m: float,
    pitch_rad: float,
    outdoor: bool,
    warm: bool,
    seed: int,
    room: Room | None = None,
) -> Background:
    """Background seen by ``camera`` aimed at ``pitch_rad`` with the subject at ``distance_m``.

    Parameters
    ----------
    warm:
        Daytime outdoors (sun-warmed ground) rather than night; no effect indoors.
    room:
        Colours, wall pattern and texture overriding the seed's (``None``: the seed's).
    """
    layout = np.random.default_rng([seed, 11])
    tex_rng = np.random.default_rng([seed, 12, camera.width, camera.height])
    h, w = camera.height, camera.width
    f = camera.focal_px
    cx, cy = w / 2.0, h / 2.0
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    elev = pitch_rad - np.arctan((ys - cy) / f)  # ray elevation above horizontal
    cam_h = camera.mount_height_m
    far = distance_m + WALL_BEHIND_M if not outdoor else BUILDING_M
    ground_z = np.where(elev < -1e-4, cam_h / np.tan(np.maximum(-elev, 1e-4)), np.inf)
    on_ground = ground_z < far
    depth = np.where(on_ground, ground_z, far).astype(np.float32)
    # world coordinates on the far plane (x right, height above ground)
    world_x = (xs - cx) / f * far
    world_h = cam_h + far * np.tan(elev)
    ground_z = np.where(on_ground, ground_z, far)
    ground_x = (xs - cx) / f * ground_z
    rgb = np.empty((h, w, 3), np.float32)
    temp = np.empty((h, w), np.float32)
    fine = _texture(tex_rng, (h, w), max(2.0, w / 400))
    if outdoor:
        sky = ~on_ground & (world_h > layout.uniform(9.0, 14.0))
        facade = ~on_ground & ~sky
        wall_col = np.array(layout.choice([(0.62, 0.55, 0.48), (0.55, 0.57, 0.6)]), np.float32)
        rgb[:] = wall_col if room is None else room.wall
        if room is not None:
            rgb *= _wall_pattern(room.pattern, world_x, world_h)[..., None]
        windows = ((np.mod(world_x, 3.0) < 1.6) & (np.mod(world_h, 3.2) > 1.2)).astype(np.float32)
        rgb -= 0.25 * windows[..., None]
        rgb[sky] = (0.62, 0.74, 0.9)
        paving = 0.45 + 0.04 * ((np.mod(ground_x, 0.8) < 0.03) | (np.mod(ground_z, 0.8) < 0.03))
        ground = (0.5, 0.49, 0.47) if room is None else room.floor
        rgb[on_ground] = np.array(ground, np.float32) * paving[on_ground, None] / 0.45
        temp[:] = 18.0 if warm else 9.0
        temp[on_ground] = 27.0 if warm else 11.0
        temp[sky] = -5.0 if warm else -15.0
        depth[sky] = SKY_M
        amp = 0.05 if room is None else room.texture
        rgb[facade | on_ground] *= (1.0 + amp * fine[facade | on_ground])[:, None]
    else:
        wall_col = np.array(
            layout.choice([(0.82, 0.8, 0.74), (0.72, 0.78, 0.8), (0.8, 0.74, 0.68)]), np.float32
        )
        if room is None:
            rgb[:] = wall_col * (1.0 + 0.03 * fine)[..., None]
        else:
            pattern = _wall_pattern(room.pattern, world_x, world_h)
            rgb[:] = np.float32(room.wall) * (pattern * (1.0 + room.texture * fine))[..., None]
        temp[:] = 21.0 + 0.3 * fine
        door_x = layout.uniform(-2.5, 2.5)
        door = (np.abs(world_x - door_x) < 0.45) & (world_h < 2.05) & ~on_ground
        rgb[door] = (0.45, 0.32, 0.22)
        temp[door] = 20.2
        board_x = door_x + layout.choice([-1.0, 1.0]) * layout.uniform(1.5, 2.5)
        board = (np.abs(world_x - board_x) < 0.6) & (np.abs(world_h - 1.5) < 0.4) & ~on_ground
        rgb[board] = (0.25, 0.4, 0.3)
        tile = 0.6 if room is None else room.tile_m
        tiles = (np.mod(ground_x, tile) < 0.015) | (np.mod(ground_z, tile) < 0.015)
        tone = (0.55, 0.52, 0.48) if room is None else room.floor
        floor = np.array(tone, np.float32) * (1.0 - 0.25 * tiles[..., None])
        rgb[on_ground] = floor[on_ground] * (1.0 + 0.04 * fine[on_ground])[:, None]
        temp[on_ground] = 19.5
    # objects far away look smoother: blur a little with depth so textures do not alias
    rgb = cv2.GaussianBlur(np.clip(rgb, 0.0, 1.0), (0, 0), 0.7)
    return Background(rgb=rgb, depth=depth, temperature=temp)
