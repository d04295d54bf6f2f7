"""The report contract.

The report (``report.json``) is what other tools depend on; fields are only ever added:

``status`` (ok | uncertain | no_reliable_signal | no_person | too_short, plus
low_frame_rate and, for live sources, source_lost; ``uncertain``: a rate whose 90 %
half-width exceeds ``rate.ok_tolerance_bpm``), ``rr_bpm`` (number or null; ``ok`` and
``uncertain`` carry one) and ``rr_ci_bpm`` (its 90 % half-width,
``rrmon.breathing.uncertainty``; every rate carries one), ``breathing``
(present | absent | unknown), ``events`` (apnea and hypopnea), ``phases``,
``valid_window_fraction``, ``modality``, ``modality_reason``, ``platform``,
``duration_s``, ``fps``, ``roi`` (box, method — keypoints, "fixed" or "motion_map" —,
confidence), ``pose`` (model, keypoint confidences, the detection ``pass`` that found the
subject), ``windows`` (start_s, end_s, accepted, rr_bpm, rr_ci_bpm, sqi,
spectral_flatness, peak_prominence, autocorr, harmonic_correction, …; seconds from the
first frame of the input), ``timing``, ``version``; ``rr_60s_bpm`` (the time-weighted
rate of the last minute, what a medic would count; null when less than half of it was
measured) and ``rr_60s_ci_bpm``, ``rr_60s_status`` (the minute's own ``ok`` or
``uncertain``, what a casualty report goes by), ``rr_60s`` (its time, measured share,
apnea seconds and gaps; ``rrmon.breathing.aggregate.minute_rate``),
``respiratory_distress`` (true | false | null when unknown; ``rrmon.triage.start``).
Heart rate (issue 32; absent when ``pulse.enabled`` is false): ``hr_bpm`` (the
SQI-weighted median of the rated windows, null when unmeasured), ``hr_10s_bpm`` (the last
10 s: what the DTC scores), ``hr_status`` (ok | unknown | not_measurable), ``hr_reason``
(why ``hr_bpm`` is null: a ``rrmon.pulse.reasons.PulseReason`` code), ``hr_flags``
(tachycardia, triage_tachycardia, bradycardia), ``hr_end_s`` (the time ``hr_10s_bpm``
refers to) and ``hr_windows`` (start_s, end_s, status, hr_bpm, sqi, snr_db, method,
reason). Reports hold no image data.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rrmon import __version__
from rrmon.breathing.aggregate import (
    WindowLog,
    decide_status,
    phases,
    rate_status,
    window_warnings,
)
from rrmon.breathing.window import WINDOW_FIELDS
from rrmon.engine import Engine
from rrmon.jsonfmt import rounded
from rrmon.outputs.atomic import write_csv
from rrmon.pose.subject import PoseRecord, Subject
from rrmon.pulse.aggregate import session_hr
from rrmon.triage.start import respiratory_distress, triage_hint


def failure_stage(status: str, subject: Subject | None) -> str | None:
    """Where the pipeline stopped: pose_detection, keypoint_alignment or sqi (paper §V-B)."""
    if status in ("ok", "uncertain", "too_short"):
        return None
    failure = subject.record.failure if subject is not None else None
    roi = subject.roi if subject is not None else None
    if roi is None and failure is not None:
        return failure.stage
    if status == "no_person":
        return "pose_detection"
    return "sqi"


def build_report(
    engine: Engine,
    log: WindowLog,
    *,
    input_name: str,
    modality_reason: str,
    warnings: Iterable[str] = (),
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The report dictionary of a finished run: its engine and its windows (see above).

    With several people (``pose.people: all``) the top-level fields describe the primary
    subject and ``people`` lists everyone (``person_report``).
    """
    subject = engine.subject
    several = engine.profile.pose.people == "all"
    primary = log.for_person(subject.track_id if subject is not None else None)
    windows = primary.windows if several else log.windows
    own = primary if several else log
    rr = own.rr_bpm
    rec = subject.record if subject is not None else PoseRecord(model=engine.tracker.model)
    status = _status(windows, rr, subject, own.rr_ci_bpm, engine.profile.rate.ok_tolerance_bpm)
    fps = [w.fps for w in windows if w.fps > 0]
    clock = engine.clock
    duration = (clock.t_last - clock.t_first) if clock.t_last is not None else 0.0
    report: dict[str, Any] = {
        "version": __version__,
        "input": input_name,
        "status": status,
        "rr_bpm": rounded(rr, 2),
        "rr_ci_bpm": rounded(own.rr_ci_bpm, 2),
        "breathing": own.breathing,
        **minute_fields(own, engine.profile.rate.ok_tolerance_bpm),
        **hr_fields(engine, own, subject.track_id if subject is not None else None),
        "events": [e.to_dict() for e in own.events],
        "phases": phases(
            windows, events=own.events, ok_tolerance_bpm=engine.profile.rate.ok_tolerance_bpm
        ),
        "valid_window_fraction": round(own.valid_fraction, 4),
        "modality": str(engine.modality),
        "modality_reason": modality_reason,
        "brightness": rounded(engine.brightness, 2),
        "platform": engine.profile.platform,
        "duration_s": rounded(duration),
        "fps": rounded(sorted(fps)[len(fps) // 2] if fps else None, 2),
        "frames": engine.frames_seen,
        "frames_dropped": engine.frames_dropped,
        "failure_stage": failure_stage(status, subject),
        "roi": _roi(subject, rec),
        "pose": {
            "model": rec.model,
            "detections": rec.detections,  # pose passes run, not people
            "inferences": rec.inferences,
            "pass": rec.pose_pass or None,
            "people_in_view": len(rec.people) if rec.person is not None else 0,
            "subject": rec.subject or None,
            "keypoint_conf": rec.keypoint_conf,
            "failure": rec.failure.detail if rec.failure else None,
            # missed re-detections of a person the view still showed (rrmon.pose.appearance)
            "misses_kept": rec.misses_kept,
        },
        "windows": [w.to_dict() for w in windows],
        "method": {
            "sqi_spectrum": engine.profile.sqi.spectrum,
            "min_coverage": engine.profile.sqi.min_coverage,
            "thresholds": engine.method.thresholds.model_dump(),
        },
        "timing": engine.timer.summary(),
        "warnings": list(
            dict.fromkeys(
                [*engine.warnings, *warnings, *window_warnings(windows, engine.method.band_bpm)]
            )
        ),
    }
    if several:
        report["primary_person_id"] = subject.track_id if subject is not None else None
        report["triage"] = triage_hint(report["breathing"], report["rr_60s_bpm"])
        report["people"] = [
            person_report(
                s,
                log.for_person(s.track_id),
                engine.profile.rate.ok_tolerance_bpm,
                hr=engine.pulse is not None,
            )
            for s in sorted(engine.tracker.subjects(), key=lambda s: s.track_id or 0)
            if s.track_id is not None
        ]
    if extra:
        report.update(extra)
    return report


def _status(
    windows: list,
    rr: float | None,
    subject: Subject | None,
    rr_ci: float | None = None,
    tolerance_bpm: float | None = None,
) -> str:
    rec = subject.record if subject is not None else None
    failure = rec.failure if rec is not None else None
    return decide_status(
        windows,
        rr,
        subject_found=subject is not None and subject.counted,
        failure_stage=failure.stage if failure else None,
        rr_ci=rr_ci,
        tolerance_bpm=tolerance_bpm,
    )


def _roi(subject: Subject | None, rec: PoseRecord) -> dict[str, Any]:
    roi = subject.roi if subject is not None else None
    return {
        "box": list(roi) if roi else None,
        "method": rec.roi_method or None,
        "keypoints_used": list(rec.keypoints_used),
        "changes_s": subject.roi_changes if subject is not None else [],
        "confidence": rec.roi_confidence if roi else None,
        "motion_map": _motion_map(rec) if roi else None,
    }


def person_report(
    subject: Subject, log: WindowLog, tolerance_bpm: float | None = None, hr: bool = False
) -> dict[str, Any]:
    """One person of ``people`` (``--people all``): the single-subject fields, per person.

    ``triage`` is START's respiratory criterion as a hint (``rrmon.triage.start``): an aid to a
    trained responder, not a diagnosis. It judges the verdict and the last minute's rate,
    the rate the casualty report carries and the live board shows, so all three agree.
    """
    rr = log.rr_bpm
    rec = subject.record
    person = rec.person
    breathing = log.breathing
    tolerance = 2.0 if tolerance_bpm is None else tolerance_bpm
    minute = minute_fields(log, tolerance)
    return {
        "id": subject.track_id,
        "box": [round(float(v), 1) for v in person.box] if person is not None else None,
        "roi": _roi(subject, rec),
        "status": _status(log.windows, rr, subject, log.rr_ci_bpm, tolerance_bpm),
        "rr_bpm": rounded(rr, 2),
        "rr_ci_bpm": rounded(log.rr_ci_bpm, 2),
        "breathing": breathing,
        "triage": triage_hint(breathing, minute["rr_60s_bpm"]),
        **minute,
        **(heart_rate_fields(log.pulse_windows(subject.track_id)) if hr else {}),
        "events": [e.to_dict() for e in log.events],
        "phases": phases(log.windows, events=log.events, ok_tolerance_bpm=tolerance),
        "valid_window_fraction": round(log.valid_fraction, 4),
        "windows": [w.to_dict() for w in log.windows],
    }


HR_WINDOW_FIELDS = ("start_s", "end_s", "status", "hr_bpm", "sqi", "snr_db", "method", "reason")


def heart_rate_fields(windows: list, now_s: float | None = None) -> dict[str, Any]:
    """``hr_bpm``, ``hr_10s_bpm``, ``hr_status``, ``hr_reason``, ``hr_flags``,
    ``hr_end_s`` and ``hr_windows`` of one subject's heart-rate windows
    (``rrmon.pulse.aggregate.session_hr``; the module docstring)."""
    return {
        **session_hr(windows, now_s).fields(),
        "hr_windows": [
            {k: v for k, v in w.to_dict().items() if k in HR_WINDOW_FIELDS} for w in windows
        ],
    }


def hr_fields(engine: Engine, log: WindowLog, person_id: int | None) -> dict[str, Any]:
    """The report's heart-rate fields of the subject ``person_id``; none where heart
    rate is off (``pulse.enabled: false``)."""
    if engine.pulse is None:
        return {}
    return heart_rate_fields(log.pulse_windows(person_id))


def minute_fields(log: WindowLog, tolerance_bpm: float = 2.0) -> dict[str, Any]:
    """``rr_60s_bpm``, ``rr_60s_ci_bpm``, ``rr_60s_status`` (``ok`` within
    ``tolerance_bpm``, ``uncertain``, or null without a rate: the casualty report's rule),
    ``rr_60s`` and ``respiratory_distress`` of the run's last minute."""
    minute = log.minute_rate()
    rr, ci = (minute.rr_bpm, minute.rr_ci_bpm) if minute else (None, None)
    return {
        "rr_60s_bpm": rounded(rr, 2),
        "rr_60s_ci_bpm": rounded(ci, 2),
        "rr_60s_status": rate_status(rr, ci, tolerance_bpm),
        "rr_60s": minute.to_dict() if minute else None,
        "respiratory_distress": respiratory_distress(log.breathing, minute),
    }


def _motion_map(rec: PoseRecord) -> dict[str, Any] | None:
    """What the motion map found when it placed the ROI (``rrmon.motion.map``)."""
    m = rec.motion
    if m is None:
        return None
    return {
        "rate_bpm": rounded(m.rate_bpm, 2),
        "coherence": rounded(m.coherence, 3),
        "contrast": rounded(m.contrast, 2),
        "cells": int(m.mask.sum()),
    }


def write_windows_csv(path: str | Path, report: dict[str, Any]) -> Path:
    """The report's windows as ``windows.csv``; with several people, everyone's, each row
    with its ``person_id``."""
    if "people" in report:
        rows = [w for p in report["people"] for w in p["windows"]]
        return write_csv(path, rows, (*WINDOW_FIELDS, "person_id"))
    return write_csv(path, report["windows"], WINDOW_FIELDS)
