"""``rrmon simulate``: render a scenario video with its ground truth (issues 3, 13, 14).

``--people N`` renders N people (1–4); person 1 is described by ``--distance``,
``--pose`` and ``--breathing``, the others are drawn from the seed unless the
per-person lists say otherwise (``--person-rates 10,18,28`` or
``--person-breathing steady:10,steady:18,paper``, ``--person-distances 2,4,6``,
``--person-poses standing,seated,lying``; an empty entry, ``2,,6``, is drawn). A
list alone sets the number of people.

``--robot-motion trot|approach|wheeled|pan|sidestep|none`` moves the camera as the robot
does (``rrmon.simulate.robot``; ``--approach-to``, ``--approach-start``, ``--robot-speed``
for an approach; ``--sidestep`` and ``--background-behind`` for a sidestep, whose
background slides against the subject by parallax; ``--gait drawn`` for a trot or a
wheeled robot's figures drawn from the seed, ``--rolling-shutter MS`` for a CMOS camera's
row read-out); the per-frame truth goes to the sidecar's ``robot_motion``.

``--heart-rate BPM`` renders a pulse in everyone's skin (issue 32;
``rrmon.simulate.pulse``): the primary subject's at BPM, the others' drawn from the seed
(``--heart-rate drawn``: everyone's drawn, 45–150 BPM); without it there is no pulse and
every video is the one rendered before, to the byte. ``--crf`` sets the x264 quality
(default 18): a face's pulse of a few tenths of a per cent survives CRF 10 at 2–3 m, not
the default (docs/heart-rate.md).

Size and rate (issue 33, item 20): without ``--camera``, the video is the demo's, the
modality's camera of the paper's table scaled to at most ``QUICK_WIDTH`` pixels wide and
``QUICK_FPS`` frames a second (SPOT's 1920×1080 at 30 fps becomes 960×540 at 15 fps:
the 70 s protocol in ~85 MB and under half a minute on two cores, not ~410 MB); a
camera named with ``--camera`` keeps its table's size and rate; ``--resolution`` and
``--fps`` override either. ``--modalities`` renders every camera at its table's size
(one ``--resolution`` would be every camera's). A bar (a line every few seconds in a
log) shows the rendering going on; the last line gives the file's size.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from rrmon.config import Modality
from rrmon.errors import Interrupted, UsageError
from rrmon.outputs.destinations import Outputs, check_destinations

if TYPE_CHECKING:
    from rrmon.commands.progress import Step
    from rrmon.simulate.spec import Scenario

QUICK_WIDTH = 960  # the demo's size: SPOT's 1920×1080 camera at half its width
QUICK_FPS = 15.0  # the demo's rate: a breath at the band's top still has 25 frames


def _state(paths: list[Path]) -> list[tuple[int, int] | None]:
    """(inode, mtime) of each path, None where missing: what an interrupt may have changed."""
    out: list[tuple[int, int] | None] = []
    for p in paths:
        try:
            st = p.stat()
        except OSError:
            out.append(None)
            continue
        out.append((st.st_ino, st.st_mtime_ns))
    return out


def _interrupted(paths: list[Path], before: list[tuple[int, int] | None]) -> Interrupted:
    """Ctrl-C: say whether the outputs are as they were, or which were left unfinished."""
    changed = [str(p) for p, b, a in zip(paths, before, _state(paths), strict=True) if a != b]
    if not changed:
        return Interrupted(f"interrupted; nothing written ({paths[0]} unchanged)")
    return Interrupted(f"interrupted; {', '.join(changed)} may be incomplete: simulate again")


def _resolution(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit():
        raise UsageError(f"--resolution must look like 640x360, got {text!r}")
    return int(w), int(h)


def quick_output(
    modality: Modality,
    camera: str | None,
    resolution: tuple[int, int] | None,
    fps: float | None,
) -> tuple[tuple[int, int] | None, float | None]:
    """The size and rate to render: those given; for a camera named with ``--camera``
    its table's (None); else the modality's camera scaled to at most ``QUICK_WIDTH``
    pixels wide (its aspect kept, even sides) and ``QUICK_FPS``.

    >>> from rrmon.config import Modality
    >>> quick_output(Modality.RGB, None, None, None)
    ((960, 540), 15.0)
    >>> quick_output(Modality.THERMAL, None, None, None)  # the FLIR C5: 640×480 at 10 fps
    (None, None)
    >>> quick_output(Modality.RGB, "spot-rgb", None, None)  # a camera named: as in the table
    (None, None)
    >>> quick_output(Modality.RGB, None, (640, 360), 30.0)
    ((640, 360), 30.0)
    """
    from rrmon.simulate.cameras import camera_for

    if camera is not None:
        return resolution, fps
    cam = camera_for(modality)
    if resolution is None and cam.width > QUICK_WIDTH:
        resolution = (QUICK_WIDTH, 2 * round(cam.height * QUICK_WIDTH / cam.width / 2))
    if fps is None and cam.fps > QUICK_FPS:
        fps = QUICK_FPS
    return resolution, fps


def _modality(text: str) -> Modality:
    try:
        return Modality(text.strip().lower())
    except ValueError:
        choices = ", ".join(m.value for m in Modality)
        raise UsageError(f"unknown modality {text!r}; choose from {choices}") from None


def _list(text: str | None, name: str) -> list[str | None] | None:
    if text is None:
        return None
    items = [t.strip() or None for t in text.split(",")]
    if not items or all(t is None for t in items):
        raise UsageError(f"{name} needs comma-separated values, got {text!r}")
    return items


def _floats(text: str | None, name: str) -> list[float | None] | None:
    items = _list(text, name)
    if items is None:
        return None
    try:
        return [float(t) if t is not None else None for t in items]
    except ValueError:
        raise UsageError(f"{name} needs numbers, got {text!r}") from None


def _people(
    people: int | None,
    breathing: str | None,
    rates: str | None,
    distances: str | None,
    poses: str | None,
) -> tuple[int, dict[str, list | None]]:
    """The number of people and the per-person lists, checked against each other."""
    if breathing is not None and rates is not None:
        raise UsageError("give --person-breathing or --person-rates, not both")
    specs = _list(breathing, "--person-breathing")
    rate_list = _floats(rates, "--person-rates")
    if rate_list is not None:
        specs = [f"steady:{r:g}" if r is not None else None for r in rate_list]
    lists = {
        "person_breathing": specs,
        "person_distances": _floats(distances, "--person-distances"),
        "person_poses": _list(poses, "--person-poses"),
    }
    sizes = {len(v) for v in lists.values() if v is not None}
    if len(sizes) > 1:
        raise UsageError("the --person-* lists must all have one entry per person")
    n = people if people is not None else (sizes.pop() if sizes else 1)
    if sizes and n not in sizes and people is not None:
        raise UsageError(f"--people {people} but the --person-* lists have {sizes.pop()} entries")
    return n, lists


def simulate_command(
    out: Path = typer.Argument(..., help="OUT.mp4, or a folder with --modalities"),
    modality: str = typer.Option("rgb", help="rgb | nir | thermal | lowlight"),
    modalities: str | None = typer.Option(
        None, help="several modalities of one robot, same scene, e.g. rgb,nir,thermal"
    ),
    camera: str | None = typer.Option(
        None, help="camera of the paper's platform table, at its own size and rate"
    ),
    resolution: str | None = typer.Option(
        None,
        help=f"WxH (default: the camera's, at most {QUICK_WIDTH} wide without --camera)",
        show_default=False,
    ),
    fps: float | None = typer.Option(
        None,
        help=f"frame rate (default: the camera's, at most {QUICK_FPS:g} without --camera)",
        show_default=False,
    ),
    distance: float = typer.Option(2.0, help="robot-to-subject distance in metres (2–8)"),
    pose: str = typer.Option("standing", help="standing | seated | lying"),
    breathing: str = typer.Option("paper", help="paper | steady:RATE[+hold:START-END] | file:CSV"),
    duration: float = typer.Option(70.0, help="seconds"),
    seed: int = typer.Option(0, help="seed of every random choice"),
    environment: str = typer.Option(
        "indoor-lit", help="indoor-lit | indoor-dark | outdoor-lit | outdoor-dark"
    ),
    person: str | None = typer.Option(None, help="photograph of the subject (default bus.jpg)"),
    lights_off_at: float | None = typer.Option(None, help="the light goes off at this second"),
    lying: str | None = typer.Option(None, help="lying pose: supine | side (default: drawn)"),
    head: str | None = typer.Option(None, help="lying: head to the left | right (default: drawn)"),
    cover: str | None = typer.Option(
        None, help="lying: legs under none | blanket | debris (default: drawn)"
    ),
    sway: float = typer.Option(
        1.0, help="scale of the postural sway (1: physiological, 0: perfectly still)"
    ),
    vibration: float = typer.Option(
        1.0, help="scale of the standing robot's shake (1: default, 0: a rigid tripod)"
    ),
    people: int | None = typer.Option(None, help="number of people in the scene (1–4)"),
    person_breathing: str | None = typer.Option(
        None, help="breathing of each person, e.g. steady:10,steady:18,paper"
    ),
    person_rates: str | None = typer.Option(
        None, help="steady rate of each person in BPM, e.g. 10,18,28"
    ),
    person_distances: str | None = typer.Option(
        None, help="distance of each person in metres, e.g. 2,4,6"
    ),
    person_poses: str | None = typer.Option(
        None, help="pose of each person, e.g. standing,seated,lying"
    ),
    robot_motion: str = typer.Option(
        "none", help="the robot's own motion: none | trot | approach | wheeled | pan | sidestep"
    ),
    approach_to: float = typer.Option(3.0, help="approach: the distance it stops at (m)"),
    approach_start: float = typer.Option(10.0, help="approach: the second it sets off"),
    robot_speed: float | None = typer.Option(
        None, help="approach: speed in m/s (default: the platform's)"
    ),
    sidestep: float = typer.Option(0.3, help="sidestep: how far the robot shifts either way (m)"),
    background_behind: float = typer.Option(
        3.0, help="sidestep: the background's distance behind the subject (m; parallax)"
    ),
    gait: str = typer.Option(
        "platform", help="trot/wheeled figures: the platform's, or 'drawn' from --seed"
    ),
    rolling_shutter: float = typer.Option(
        0.0, help="rolling shutter: the frame's row read-out time in ms (0: a global shutter)"
    ),
    heart_rate: str | None = typer.Option(
        None,
        help="a pulse in the skin: the primary subject's rate in BPM (the others' drawn), "
        "or 'drawn' for everyone's; default: no pulse",
        show_default=False,
    ),
    crf: int | None = typer.Option(
        None,
        help="x264 constant rate factor, 0–51 (default 18; a pulse survives 10 at 2–3 m)",
        show_default=False,
    ),
) -> None:
    """Render breathing people as seen by a robot camera; truth goes to OUT.json."""
    from rrmon.simulate import crowd_scenario
    from rrmon.simulate.randomize import Variation
    from rrmon.simulate.robot import RobotMotion

    n, lists = _people(people, person_breathing, person_rates, person_distances, person_poses)
    size, rate = _resolution(resolution), fps
    if modalities is None:  # several cameras: each at its table's size (module docstring)
        size, rate = quick_output(_modality(modality), camera, size, rate)
    scenario = crowd_scenario(
        n,
        **lists,
        modality=_modality(modality),
        camera=camera,
        resolution=size,
        fps=rate,
        distance_m=distance,
        pose=pose,
        breathing=breathing,
        duration_s=duration,
        seed=seed,
        environment=environment,
        person=person,
        lights_off_at=lights_off_at,
        orientation=lying,
        head=head,
        cover=cover,
        sway=sway,
        vibration=vibration,
        robot=RobotMotion(
            robot_motion.strip().lower(),
            approach_to,
            approach_start,
            robot_speed,
            sidestep_m=sidestep,
            background_m=background_behind,
            gait=gait.strip().lower(),
            rolling_shutter_ms=rolling_shutter,
        ),
        heart_rate=_heart_rate(heart_rate),
        variation=None if crf is None else Variation(crf=crf),
    )
    inputs = [person, breathing.removeprefix("file:") if breathing.startswith("file:") else None]
    if modalities is not None:
        _write_modalities(scenario, [_modality(m) for m in modalities.split(",") if m.strip()],
                          out, inputs)  # fmt: skip
    else:
        _write_video(scenario, out, inputs, n)


def _heart_rate(text: str | None) -> float | str | None:
    """``--heart-rate``: None (no pulse), ``drawn`` or a number of BPM.

    >>> _heart_rate("72"), _heart_rate("Drawn"), _heart_rate(None)
    (72.0, 'drawn', None)
    """
    from rrmon.simulate.pulse import DRAWN

    if text is None:
        return None
    if text.strip().lower() == DRAWN:
        return DRAWN
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"--heart-rate needs a rate in BPM or 'drawn', got {text!r}") from None


def _write_modalities(
    scenario: Scenario, mods: list[Modality], out: Path, inputs: list[str | None]
) -> None:
    """One MP4 and sidecar per modality of one robot into the folder ``out``."""
    from rrmon.commands.progress import megabytes
    from rrmon.simulate import simulate_multi

    if out.suffix.lower() == ".mp4":
        raise UsageError("with --modalities, OUT is a folder (one MP4 per modality)")
    names = [f"{m.value}.{ext}" for m in mods for ext in ("mp4", "json")]
    _warn(check_destinations(inputs, Outputs(folders={"OUT": (out, names)})))
    paths_out = [out / n for n in names]
    before = _state(paths_out)
    videos = [p for p in paths_out if p.suffix == ".mp4"]
    try:
        with _rendering(f"rendering {', '.join(p.name for p in videos)}", videos):
            paths = simulate_multi(scenario, mods, out)
    except KeyboardInterrupt:
        raise _interrupted(paths_out, before) from None
    for mod, path in paths.items():
        size = megabytes(path.stat().st_size)
        typer.echo(f"{mod.value}: {path} (+ {path.with_suffix('.json').name}), {size}")


def _write_video(scenario: Scenario, out: Path, inputs: list[str | None], n: int) -> None:
    """``out`` (MP4) and its truth sidecar, and one line saying what was rendered."""
    from rrmon.commands.progress import megabytes
    from rrmon.simulate import simulate

    if out.suffix.lower() != ".mp4":
        raise UsageError(f"OUT must end in .mp4, got {out}")
    sidecar = out.with_suffix(".json")
    cam = scenario.validated().resolved_camera()  # a bad option before "replacing …"
    _warn(check_destinations(inputs, Outputs(files={"OUT": out, "OUT's truth": sidecar})))
    before = _state([out, sidecar])
    what = f"rendering {out.name} ({scenario.duration_s:g} s, {cam.width}x{cam.height}@{cam.fps:g})"
    try:
        with _rendering(what, [out]):
            doc = simulate(scenario, out)
    except KeyboardInterrupt:
        raise _interrupted([out, sidecar], before) from None
    rates = ", ".join(f"{p['truth']['expected_rr_bpm']:.1f}" for p in doc["people"])
    who = f"{len(doc['people'])} people, expected RR {rates}" if n > 1 else f"expected RR {rates}"
    if "pulse" in doc:
        beats = ", ".join(f"{p['pulse']['mean_hr_bpm']:.1f}" for p in doc["people"])
        who += f" BPM, HR {beats}"
    typer.echo(
        f"{out}: {doc['frames']} frames {doc['camera']['width']}x{doc['camera']['height']}"
        f"@{doc['camera']['fps']:g} ({doc['camera']['name']}), {who} BPM, "
        f"rendered in {doc['render_s']:.1f} s, {megabytes(out.stat().st_size)}"
    )


def _rendering(description: str, videos: list[Path]) -> Step:
    """The rendering's progress on stderr: the bytes of ``videos`` written so far."""
    from rrmon.commands.progress import Step, written_since
    from rrmon.commands.summary import err_console

    since = time.time() - 1.0  # a coarse file clock may stamp a new file a little early
    return Step(err_console, description, written=lambda: written_since(videos, since))


def _warn(notices: list[str]) -> None:
    for line in notices:
        typer.echo(f"warning: {line}", err=True)


def register(app: typer.Typer) -> None:
    """Add ``rrmon simulate`` to ``app``."""
    app.command("simulate")(simulate_command)
