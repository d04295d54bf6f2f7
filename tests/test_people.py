"""Every casualty in view (issue 14): identities, per-person windows, START hints.

Pose is scripted: the test says where each person is at each re-detection, so identity
persistence is checked against known trajectories (people who move a little, cross,
leave and return). Frames are textured and breathe in three separate chest regions at
different rates, so each person's windows can be checked against their own rate.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_faults_engine import person

from rrmon.config import Modality, load_profile
from rrmon.engine import Engine, run
from rrmon.frames import ArrayFrame
from rrmon.outputs.report import build_report
from rrmon.triage.start import ABNORMAL_LOW, APNEIC, IMMEDIATE, NOT_ASSESSED, WITHIN, triage_hint

H, W = 120, 320
RATES = {0: 10.0, 1: 18.0, 2: 28.0}  # BPM of the person whose chest starts at x = 20 + 100 k
FAST = {"redetect_s": 1.0}
ALL = load_profile("generic", overrides={"pose": {"people": "all", **FAST}})
ONE = load_profile("generic", overrides={"pose": FAST})


class Timeline:
    """A pose estimator that reports the people a test places at the current time."""

    name = "scripted"

    def __init__(self, where) -> None:
        self.where = where  # t -> list of (x0, size, shoulder height, score)
        self.t = 0.0
        self.calls = 0

    def detect(self, rgb: np.ndarray) -> list:
        self.calls += 1
        out = []
        for x0, size, top, score in self.where(self.t):
            out.append(
                person(x0=x0, x1=x0 + size, y_shoulder=top, y_hip=top + 1.3 * size, score=score)
            )
        return out


def scene(duration_s: float, fps: float = 10.0, seed: int = 0):
    """Textured frames; three chest regions (x = 20–80, 120–180, 220–280) breathe."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(60, 190, (H, W)).astype(np.float32)
    for k in range(int(duration_s * fps)):
        t = k / fps
        img = base.copy()
        for i, rate in RATES.items():
            x0 = 20 + 100 * i
            img[30:100, x0 : x0 + 60] += 6.0 * np.sin(2 * np.pi * rate / 60.0 * t)
        img += rng.normal(0, 0.5, img.shape)
        yield t, np.clip(img, 0, 255).astype(np.uint8)


def drive(pose: Timeline, duration_s: float, profile=ALL):
    engine = Engine(profile, Modality.RGB, pose=pose)

    def frames():
        for t, img in scene(duration_s):
            pose.t = t
            yield ArrayFrame(t, np.repeat(img[..., None], 3, axis=2))

    return engine, run(frames(), engine)


def ids_by_place(engine: Engine) -> dict[int, float]:
    """Each identity's last chest ROI centre (x), for checking who is who."""
    return {
        s.track_id: (s.roi[0] + s.roi[2]) / 2
        for s in engine.tracker.subjects()
        if s.roi is not None
    }


def test_identities_persist_through_small_moves_a_crossing_and_leaving_and_returning() -> None:
    def where(t: float):
        wobble = 2.0 * np.sin(t)
        a = (20 + wobble, 60, 30, 0.9)  # stays, moves a little
        # b and c swap places between 12 and 20 s; b is nearer: bigger and lower in view
        f = float(np.clip((t - 12.0) / 8.0, 0.0, 1.0))
        b = (120 + 100 * f, 64, 36, 0.9)
        c = (220 - 100 * f, 46, 18, 0.8)
        people = [a, b]
        if not 24.0 <= t < 30.0:  # c leaves for six seconds and comes back
            people.append(c)
        return people

    pose = Timeline(where)
    seen: list[dict[int, float]] = []
    engine = Engine(ALL, Modality.RGB, pose=pose)
    wall = np.random.default_rng(7).uniform(60, 190, (H, W)).astype(np.uint8)
    for t, img in scene(40.0):
        pose.t = t
        if 24.0 <= t < 30.0:  # where c stood (x 120–138 by then), the view shows the wall
            img[15:85, 110:148] = wall[15:85, 110:148]
        engine.push(ArrayFrame(t, np.repeat(img[..., None], 3, axis=2)))
        seen.append(ids_by_place(engine))
    first, last = seen[80], seen[-1]  # 8 s: after the discarded start and the first passes
    assert len(first) == 3
    a_id = min(first, key=lambda k: first[k])
    b_id = sorted(first, key=lambda k: first[k])[1]
    c_id = max(first, key=lambda k: first[k])
    assert last[a_id] < 90  # a stayed on the left
    assert last[b_id] > last[c_id]  # b and c swapped places and kept their identities
    assert set(last) == {a_id, b_id, c_id}  # c came back as c, not as a fourth person
    c = next(s for s in engine.tracker.subjects() if s.track_id == c_id)
    assert c.absent and 24.0 <= c.absent[0][0] <= 27.0  # the absence was noticed


def test_a_person_the_detector_misses_while_the_view_still_shows_them_is_not_absent() -> None:
    """Pose drops the third person for six seconds, but nothing in the frame changed:
    the misses are the detector's (``rrmon.pose.appearance``), not a departure."""

    def where(t: float):
        people = [(20 + 100 * i, 60, 30, 0.9) for i in RATES]
        return people if not 24.0 <= t < 30.0 else people[:2]

    engine, log = drive(Timeline(where), 40.0)
    report = build_report(engine, log, input_name="x", modality_reason="test")
    third = max(engine.tracker.subjects(), key=lambda s: s.roi[0])
    assert not third.absent and third.record.misses_kept >= 3
    assert not any("left the view" in w for w in report["warnings"])


def test_each_person_gets_their_own_rate_and_the_report_lists_everyone() -> None:
    pose = Timeline(lambda t: [(20 + 100 * i, 60, 30, 0.9) for i in RATES])
    engine, log = drive(pose, 45.0)
    report = build_report(engine, log, input_name="x", modality_reason="test")
    json.dumps(report, allow_nan=False)
    people = {p["id"]: p for p in report["people"]}
    assert len(people) == 3 and report["primary_person_id"] in people
    for p in people.values():
        rate = RATES[int(round(((p["roi"]["box"][0] + p["roi"]["box"][2]) / 2 - 50) / 100))]
        assert p["rr_bpm"] == pytest.approx(rate, abs=1.0), p["id"]
        # START on the minute's rate, as the casualty report and the board (issue 33, item 17)
        assert p["triage"] == triage_hint(p["breathing"], p["rr_60s_bpm"])
        assert all(w["person_id"] == p["id"] for w in p["windows"])
    assert report["rr_bpm"] == people[report["primary_person_id"]]["rr_bpm"]
    assert {w.person_id for w in log.windows} == set(people)


def test_a_persons_windows_equal_a_single_subject_run_on_that_person() -> None:
    """One pose pass serves everyone: each person's windows are what the engine gives
    when that person is the only one in view (the SQI and rate fields; the amplitude's
    noise floor reads blocks away from everyone, so it differs)."""
    same = ("start_s", "end_s", "accepted", "rr_bpm", "sqi", "spectral_flatness",
            "peak_prominence", "autocorr", "coverage", "fps")  # fmt: skip
    everyone = Timeline(lambda t: [(20 + 100 * i, 60, 30, 0.9) for i in RATES])
    engine, log = drive(everyone, 35.0)
    for s in engine.tracker.subjects():
        x0 = s.record.person.box[0] + 5
        alone = Timeline(lambda t, x0=x0: [(x0, 60, 30, 0.9)])
        _, solo = drive(alone, 35.0, ONE)
        mine = [w.to_dict() for w in log.for_person(s.track_id).windows]
        theirs = {w.start_s: w.to_dict() for w in solo.windows}
        assert mine
        for w in mine:
            assert {k: w[k] for k in same} == {k: theirs[w["start_s"]][k] for k in same}


@pytest.mark.parametrize(
    ("breathing", "rr", "hint"),
    [
        ("absent", None, APNEIC),
        ("absent", 15.0, APNEIC),
        ("present", 30.01, IMMEDIATE),
        ("present", 30.0, WITHIN),
        ("present", 10.0, WITHIN),
        ("present", 9.99, ABNORMAL_LOW),
        ("unknown", None, NOT_ASSESSED),
        ("unknown", 20.0, WITHIN),
    ],
)
def test_start_respiratory_criteria_at_each_boundary(breathing, rr, hint) -> None:
    assert triage_hint(breathing, rr) == hint


def test_single_subject_reports_are_unchanged_by_the_people_option() -> None:
    pose = Timeline(lambda t: [(20 + 100 * i, 60, 30, 0.9) for i in RATES])
    engine, log = drive(pose, 25.0, ONE)
    report = build_report(engine, log, input_name="x", modality_reason="test")
    assert "people" not in report and "primary_person_id" not in report
    assert all("person_id" not in w for w in report["windows"])


def test_the_terminal_summary_has_a_line_for_each_person(capsys) -> None:
    from rrmon.commands.summary import print_breathing

    pose = Timeline(lambda t: [(20 + 100 * i, 60, 30, 0.9) for i in RATES])
    engine, log = drive(pose, 25.0, ALL)
    report = build_report(engine, log, input_name="x", modality_reason="test")
    print_breathing(report)
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("person ")]
    assert len(lines) == len(report["people"]) == len(RATES)
    for line, p in zip(lines, report["people"], strict=True):
        assert line.startswith(f"person {p['id']}: {p['rr_bpm']:.1f} ± {p['rr_ci_bpm']:.1f} BPM")
        assert f"triage: {p['triage']}" in line
