"""Scenes with several casualties in view (issue 14 §5).

A ``Scenario`` describes its primary subject with its own fields (distance, pose,
breathing, ...) and up to three more people in ``Scenario.others``, each a
``PersonSpec``. Everyone stands, sits or lies at their own distance and lateral
position, breathes by their own waveform (one may hold their breath: ``paper`` or
``steady:RATE+hold:A-B``) and has their own heartbeat and sway; the camera aims at
the primary subject.

``crowd_scenario`` builds such a scenario from a few lists (rates, distances,
poses) and draws whatever is not given from the seed: distances at least
``MIN_GAP_M`` apart, steady rates at least ``MIN_RATE_GAP_BPM`` apart (so each
person's rate is identifiable), poses among standing, seated and lying. ``layout``
then spreads the people across the view so that their silhouettes do not overlap
(a pose model must be able to separate them), or raises ``UsageError`` when they
cannot fit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from rrmon.errors import UsageError
from rrmon.simulate.scene import POSES
from rrmon.simulate.spec import MAX_PEOPLE, PersonSpec, Scenario

MIN_GAP_M = 1.0
MIN_RATE_GAP_BPM = 5.0
DRAWN_RATES_BPM = (9.0, 14.0, 19.0, 24.0, 29.0)
GAP_SHARE = 0.03  # free space between silhouettes, share of the image width


def _steady_rate(spec: str) -> float | None:
    kind, _, arg = spec.partition(":")
    if kind != "steady":
        return None
    try:
        return float(arg.partition("+")[0])
    except ValueError:
        return None


def crowd_scenario(
    people: int,
    *,
    person_breathing: Sequence[str | None] | None = None,
    person_distances: Sequence[float | None] | None = None,
    person_poses: Sequence[str | None] | None = None,
    **fields: Any,
) -> Scenario:
    """A scenario of ``people`` (1–4) people; list entry *k* describes person *k*.

    Person 0 is the primary subject: an entry given for it overrides the scenario
    field (``breathing``, ``distance_m``, ``pose``); missing entries are drawn from
    ``fields["seed"]`` (see the module docstring). Other ``fields`` are ``Scenario``
    fields (``duration_s``, ``modality``, ``environment``, ...).

    Examples
    --------
    >>> sc = crowd_scenario(3, person_breathing=["steady:10", "steady:18", "paper"], seed=1)
    >>> [p.breathing for p in sc.people()]
    ['steady:10', 'steady:18', 'paper']
    """
    if not 1 <= people <= MAX_PEOPLE:
        raise UsageError(f"--people must be 1–{MAX_PEOPLE}, got {people}")
    breathing, distances, poses = person_breathing, person_distances, person_poses
    lists = {"breathing": breathing, "distances": distances, "poses": poses}
    for name, values in lists.items():
        if values is not None and len(values) != people:
            raise UsageError(f"{len(values)} {name} given for {people} people")
    seed = int(fields.get("seed", 0))
    rng = np.random.default_rng([seed, 81])
    base = Scenario(**fields)
    given_b = list(breathing or [None] * people)
    given_d = list(distances or [None] * people)
    given_p = list(poses or [None] * people)
    if given_b[0] is None:
        given_b[0] = base.breathing
    if given_d[0] is None:
        given_d[0] = base.distance_m
    if given_p[0] is None:
        given_p[0] = base.pose
    taken = [r for r in (_steady_rate(b) for b in given_b if b) if r is not None]
    if any(b is not None and _steady_rate(b) is None for b in given_b):
        taken += [15.0]  # a protocol or recording breathes around 12–18 BPM
    free_rates = [r for r in DRAWN_RATES_BPM if all(abs(r - t) >= MIN_RATE_GAP_BPM for t in taken)]
    rng.shuffle(free_rates)
    for k in range(people):
        if given_b[k] is None:
            if not free_rates:
                raise UsageError(
                    "cannot draw distinct rates for that many people; give --person-rates"
                )
            given_b[k] = f"steady:{free_rates.pop():g}"
    for k in range(people):
        if given_d[k] is None:
            options = [
                d
                for d in np.arange(2.0, 8.01, 0.5)
                if all(g is None or abs(d - g) >= MIN_GAP_M for g in given_d)
            ]
            given_d[k] = float(rng.choice(options)) if options else float(rng.uniform(2.0, 8.0))
        if given_p[k] is None:
            given_p[k] = POSES[int(rng.integers(len(POSES)))]
    primary = replace(
        base, breathing=str(given_b[0]), distance_m=float(given_d[0]), pose=str(given_p[0])
    )
    others = tuple(
        PersonSpec(float(given_d[k]), str(given_p[k]), str(given_b[k])) for k in range(1, people)
    )
    return replace(primary, others=others)


def layout(
    extents: Sequence[tuple[float, float]],
    fixed: Sequence[float | None],
    rng: np.random.Generator,
) -> list[float]:
    """Horizontal torso offsets (share of the width from the centre) for silhouettes
    that reach ``extents[k] = (left, right)`` (shares of the width) either side of their
    torso centre, keeping any ``fixed`` offset.

    Free people are placed side by side in a random order with ``GAP_SHARE`` between
    them, the group placed at random within the view; raises ``UsageError`` when they
    do not fit.
    """
    n = len(extents)
    free = [k for k in range(n) if fixed[k] is None]
    out = [float(f) if f is not None else 0.0 for f in fixed]
    taken = [
        (out[k] - extents[k][0], out[k] + extents[k][1]) for k in range(n) if fixed[k] is not None
    ]
    if not free:
        return out
    widths = {k: extents[k][0] + extents[k][1] for k in free}
    total = sum(widths.values()) + GAP_SHARE * (len(free) - 1)
    busy = sum(b - a for a, b in taken)
    if total + busy > 0.98:
        raise UsageError(_NO_FIT.format(n=n))
    order = [free[i] for i in rng.permutation(len(free))]
    x = -0.49 + (float(rng.uniform(0.0, 0.98 - total)) if not taken else 0.0)
    for k in order:
        left = x
        for a, b in sorted(taken):
            if left < b + GAP_SHARE and left + widths[k] > a - GAP_SHARE:
                left = b + GAP_SHARE
        if left + widths[k] > 0.49:
            raise UsageError(_NO_FIT.format(n=n))
        out[k] = left + extents[k][0]
        taken.append((left, left + widths[k]))
        x = left + widths[k] + GAP_SHARE
    return out


_NO_FIT = (
    "{n} people at these distances do not fit side by side in the camera's view (they "
    "would overlap); choose larger distances, other poses or fewer people"
)
