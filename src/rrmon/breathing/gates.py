"""The breathing window's gates, in the order they decide (paper §III-B…E, and beyond).

``GATES`` is every decision that can keep a respiratory window from giving a rate, one
named entry each (``rrmon.signal.gates.Gate``): the pose stage's (§III-B), the sample
gate, the camera's and the chest's motion, the breathing rule (AASM apnea, detectability),
the SQI's hard gates and threshold (Eq. (3), Table III), the rate and its harmonic checks
(§III-E) and the noise floor. Where several gates fail, the first in this order gives
the window's ``reason``: motion before breathing (a moving camera can conclude nothing
about the chest's amplitude), breathing before quality (a held breath is what a flat
window means), below-the-band breathing before the SQI of the measure that did not see
it. ``analyse_window`` (``rrmon.breathing.window``), ``check_breathing``
(``rrmon.breathing.presence``, its detection limit ``rrmon.breathing.detectability``) and
the pose stage evaluate them; every window's report lists the gates it reached
(``windows[].gates``), ``rrmon explain REASON`` prints an entry and ``docs/reasons.md``
is ``markdown()``'s output (``python -m rrmon.breathing.gates > docs/reasons.md``).

A gate is listed for a window where the window reached it: after a failure in a chain
(the sample gates; the SQI's gates; the rate and the checks on it), the gates that need
what the failed one did not give are not evaluated and not listed; the motion gates are
listed where the camera moved or the chest's motion was read, the breathing rule's where
it had an excursion to judge. The thresholds of the numbers below are the named
constants' one home; settings are the profile's (``rrmon.config``).
"""

from __future__ import annotations

import re

from rrmon.config import Modality, Profile, load_profile
from rrmon.motion.chest import MIN_PX
from rrmon.signal.gates import CORRECT, NOTE, Gate, GateTable
from rrmon.signal.rate import HARMONIC_MAX, SLOWEST_BPM
from rrmon.signal.reasons import Reason
from rrmon.signal.sqi import MIN_SAMPLES

MIN_WINDOW_SAMPLES = 4  # fewer samples in a window cannot give a frame rate
APNEA_SHARE = 0.9  # of a window's samples at the apnea level: an apnea, not its onset
# settings, modules and files (a.b, a/b.md) and constants (NAME_OF) set as code in the docs
_CODE = re.compile(r"\b(?:[a-z_/]+(?:\.[A-Za-z_]+)+|[A-Z][A-Z0-9]*_[A-Z0-9_]+)\b")
# what a moving camera cannot conclude: the chest's amplitude and slow motion are its own
MOVING_CANNOT_CONCLUDE = (
    Reason.BELOW_BAND,
    Reason.APNEA,
    Reason.APNEA_ONSET,
    Reason.BREATHING_RESUMED,
    Reason.BREATHING_ABSENT,
)

_POSE = "the pose stage's record, where the window has no samples and no chest ROI was found"
_MOVING = "in a compensated window"

GATES = GateTable(
    "breathing",
    (
        Gate(
            "person",
            _POSE,
            "a person detected before the window",
            "§III-B (rrmon.pose.subject)",
            Reason.NO_PERSON,
            "Nobody has been detected yet, so no chest was measured and the window has no samples.",
        ),
        Gate(
            "pose_detection",
            _POSE,
            "a usable person among the pose model's detections",
            "§III-B, §V-B (the paper's failure stages)",
            Reason.POSE_DETECTION,
            "The pose stage ran and found no usable person: nobody detected, or the subject "
            "not in view.",
        ),
        Gate(
            "keypoint_alignment",
            _POSE,
            "shoulder and hip keypoints that place a chest ROI inside the image",
            "§III-B, §V-B (rrmon.pose.roi)",
            Reason.KEYPOINT_ALIGNMENT,
            "A person was found, but their keypoints gave no chest ROI (shoulders or hips "
            "not visible, the chest outside the image).",
        ),
        Gate(
            "roi_ready",
            "when the chest ROI was first found, where the window's samples leave a hole",
            "the ROI found before the window began",
            "rrmon (rrmon.pose.subject)",
            Reason.ROI_NOT_READY,
            "The window began before the chest ROI was found: the hole at its start is the "
            "search for the subject, not a gap in the frames.",
        ),
        Gate(
            "samples",
            "the number of the chest's samples inside the window",
            f"at least MIN_WINDOW_SAMPLES ({MIN_WINDOW_SAMPLES})",
            "rrmon: fewer samples cannot give a frame rate",
            Reason.NO_SAMPLES,
            "A chest ROI, but too few samples in the window to tell its frame rate.",
        ),
        Gate(
            "frame_rate",
            "the samples' frame rate: 1 / their median interval (Hz)",
            "at least window.min_fps",
            "rrmon; a breath at the band's top (35 BPM) needs several samples per cycle",
            Reason.LOW_FRAME_RATE,
            "Below the least frame rate the window is unusable: no number rather than a wrong one.",
            setting="window.min_fps",
        ),
        Gate(
            "frame_gap",
            "the longest hole between the samples, or at either edge of the window (s)",
            "at most window.max_gap_s",
            "rrmon; drspot rejects windows with gaps and jitter",
            Reason.FRAME_GAP,
            "A hole in the samples (dropped frames, a stalled stream) would be filled by "
            "the resampling with a straight line that the band-pass reads as a breath.",
            setting="window.max_gap_s",
        ),
        Gate(
            "subject_present",
            "the subject's absences from the view (rrmon.pose)",
            "no absence overlapping the window",
            "§V-B (rrmon.pose.subject)",
            Reason.SUBJECT_LOST,
            "The subject left the view during the window: its samples are not all theirs.",
        ),
        Gate(
            "camera_explained",
            "the share of the selected chest blocks' in-band power that the camera's motion "
            f"explained (motion_explained), {_MOVING}",
            "below ego.max_explained",
            "issue 22: a fit that leaves a tenth of the camera's motion leaves, where the "
            "camera carried nine tenths of the power, a remainder a third of the chest's",
            Reason.CAMERA_MOTION,
            "While the camera moves, its motion is fitted out of every block "
            "(rrmon.motion.compensation); where it carried this much of the chest's in-band "
            "power, what is left is as much the camera's non-linear remainder as the chest's.",
            setting="ego.max_explained",
        ),
        Gate(
            "camera_lost",
            f"the share of the window's frames without an estimate of the camera's motion, "
            f"{_MOVING}",
            "at most ego.max_lost",
            "issue 22",
            Reason.CAMERA_MOTION,
            "The motion of frames without an estimate cannot be removed from the chest.",
            setting="ego.max_lost",
        ),
        Gate(
            "camera_zoom",
            f"the range of the camera's zoom over the window, % (motion_scale_pct), {_MOVING}",
            "at most ego.max_zoom_pct",
            "issue 22",
            Reason.CAMERA_MOTION,
            "An approach: the chest ROI was redrawn during the window, so no one gain per "
            "block holds across it.",
            setting="ego.max_zoom_pct",
        ),
        Gate(
            "camera_turn",
            f"the range of the camera's rotation over the window, degrees "
            f"(motion_rotation_deg), {_MOVING}",
            "at most ego.max_turn_deg",
            "issue 22",
            Reason.CAMERA_MOTION,
            "A turn redraws the chest ROI as an approach does.",
            setting="ego.max_turn_deg",
        ),
        Gate(
            "platform_motion",
            "the chest's image displacement that the robot's IMU and odometry imply, px rms "
            "(platform_motion_px), where the image gave no estimate of the camera's motion",
            "at most ego.moving_fraction × the frame's width",
            "the motion field of a pinhole camera (Longuet-Higgins & Prazdny, Proc. R. Soc. "
            "Lond. B 208, 1980); issue 22",
            Reason.CAMERA_MOTION,
            "The robot says it moved and nothing measured the motion in the image to remove it.",
            setting="ego.moving_fraction",
        ),
        Gate(
            "chest_motion",
            "the chest's rigid displacement above three times the band's top, px rms "
            "(chest_motion_px), where the camera's motion could not be measured and no "
            "IMU or odometry was read",
            "at most the largest of ego.moving_fraction × the frame's width, "
            f"rrmon.motion.chest.MIN_PX ({MIN_PX} px) and three times both the measure's "
            "noise and the background's fast motion",
            "issue 22; benchmarks/results/motion.md",
            Reason.CHEST_MOTION,
            "Breathing never moves the chest rigidly at a few hertz: the camera's gait, a "
            "vibration or the body did, and nothing measured it to remove it.",
            setting="ego.moving_fraction",
        ),
        Gate(
            "moving_verdict",
            "whether the camera moved (camera_moving) and the reason the gates below give",
            "none of " + ", ".join(MOVING_CANNOT_CONCLUDE) + " while the camera moves",
            "issue 22",
            Reason.CAMERA_MOTION,
            "A moving camera changes the chest signal's amplitude and leaves its own slow "
            "motion (a slide, a pan, a stance's sway) in it, so a moving window concludes "
            "no absence, apnea or breathing slower than the band: that reason becomes "
            "camera_motion. Every moving window's verdict is unknown unless present, and "
            "the breathing baseline and events stay as they were before it.",
        ),
        Gate(
            "apnea",
            "the share of the window's samples whose excursion is at breathing.apnea_ratio "
            "of the subject's baseline or below (against a baseline)",
            f"below APNEA_SHARE ({APNEA_SHARE}); below breathing.transition_fraction "
            "within an ongoing event whose last sample is low",
            "AASM Scoring Manual v2.6, respiratory rule 1A (a drop of ≥ 90 % for ≥ 10 s)",
            Reason.APNEA,
            "No breathing excursion is left: the subject's breathing stopped.",
            setting="breathing.transition_fraction",
        ),
        Gate(
            "apnea_onset",
            "the same share, and whether the window's last sample is low",
            "below breathing.transition_fraction, or the last sample not low",
            "AASM Scoring Manual v2.6, rule 1A",
            Reason.APNEA_ONSET,
            "Breathing stopped partway through the window.",
            setting="breathing.transition_fraction",
        ),
        Gate(
            "breathing_resumed",
            "the same share, and whether the window's last sample is low",
            "below breathing.transition_fraction, or the last sample low",
            "AASM Scoring Manual v2.6, rule 1A",
            Reason.BREATHING_RESUMED,
            "Breathing came back partway through the window.",
            setting="breathing.transition_fraction",
        ),
        Gate(
            "breathing_absent",
            "the share of the window's samples at the noise floor, without a baseline, "
            "where breathing would have shown (detection_limit), two windows in a row",
            "below 1: three quarters of the chest within breathing.snr_absent noise floors "
            "in every sample",
            "rrmon.breathing.presence (χ² of the in-band power); Droitcour et al., IEEE "
            "Trans. MTT 52(3), 2004",
            Reason.BREATHING_ABSENT,
            "At the noise floor, never seen breathing, where the weakest normal breathing "
            "would have stood out: breathing is absent.",
            setting="breathing.snr_absent",
        ),
        Gate(
            "scale",
            "the subject's scale (pixels per metre, from the torso keypoints) and the "
            "measures' sensitivity to a shift, without a baseline",
            "a scale and a sensitivity in some measure",
            "rrmon.breathing.detectability",
            Reason.NO_SCALE,
            "Without the subject's size nothing says whether breathing would show, so an "
            "unknown verdict says why (windows[].breathing_note).",
            kind=NOTE,
        ),
        Gate(
            "detection_limit",
            "how many noise floors the weakest normal breathing (breathing.min_excursion_mm) "
            "would stand above the noise, in the measure where it stands highest "
            "(expected_snr), without a baseline",
            "at least breathing.detect_snr",
            "4–12 mm of chest-wall excursion in quiet breathing (Droitcour et al., IEEE "
            "Trans. MTT 52(3), 2004); χ² with ν ≈ 13 (rrmon.breathing.detectability)",
            Reason.BELOW_DETECTION_LIMIT,
            "Below the detection limit, a quiet chest is no sign of absent breathing: the "
            "verdict is unknown, and says why (windows[].breathing_note).",
            kind=NOTE,
            setting="breathing.detect_snr",
        ),
        Gate(
            "below_band",
            "the unfiltered spectrum at half the window's rate: its peak's power over the "
            "power at the rate, in every measure whose rate the gates below accepted "
            "(the largest)",
            f"below HARMONIC_MAX ({HARMONIC_MAX}), where half the rate lies between "
            f"SLOWEST_BPM ({SLOWEST_BPM}) and the band's low edge",
            "beyond §III-E, whose subharmonic tests cannot correct to a rate outside the "
            "band (rrmon.signal.rate.below_band)",
            Reason.BELOW_BAND,
            "Breathing at 5–7 BPM puts its second harmonic inside the band, where it passes "
            "for the rate; breathing slower than the band is the subject's, whichever "
            "measure showed it.",
        ),
        Gate(
            "too_few_samples",
            "the number of samples of the window's retained signals",
            f"at least rrmon.signal.sqi.MIN_SAMPLES ({MIN_SAMPLES})",
            "§III-D",
            Reason.TOO_FEW_SAMPLES,
            "Fewer samples cannot hold a respiratory cycle.",
        ),
        Gate(
            "spectral_flatness",
            "SF, the spectral flatness (Wiener entropy) of the in-band Welch PSD",
            "below thresholds.flatness_max, per modality",
            "§III-D, Eq. (2), Table III (hard gate)",
            Reason.SPECTRAL_FLATNESS,
            "A flat spectrum is noise. A hard gate: a failure caps the SQI below its threshold.",
            setting="thresholds.flatness_max",
        ),
        Gate(
            "peak_prominence",
            "P, the dominant in-band spectral peak over the in-band median",
            "above thresholds.prominence_min, per modality",
            "§III-D, Table III (hard gate)",
            Reason.PEAK_PROMINENCE,
            "Without a prominent peak there is no rhythm to count. A hard gate, as above.",
            setting="thresholds.prominence_min",
        ),
        Gate(
            "sqi",
            "SQI = w_f·(1 − SF) + w_p·min(1, P / sqi.prominence_scale) + w_a·R_ac, on "
            "z-normalised signals (R_ac: the autocorrelation at the dominant period)",
            "at least thresholds.sqi_min, per modality",
            "§III-D, Eq. (3), Table III",
            Reason.SQI,
            "The paper's signal quality index: spectral shape, peak and periodicity, "
            "independent of amplitude.",
            setting="thresholds.sqi_min",
        ),
        Gate(
            "coverage",
            "the share of the window in which the respiratory component is present (its "
            "envelope above 0.2 of its 95th percentile)",
            "at least sqi.min_coverage",
            "beyond the paper (rrmon.signal.sqi.coverage)",
            Reason.COVERAGE,
            "A window that straddles the start of a breath-hold holds breathing in too "
            "little of it to give the window's rate.",
            setting="sqi.min_coverage",
        ),
        Gate(
            "rate",
            "the FFT and autocorrelation estimates of the retained signals (how many were "
            "in the band)",
            "at least one estimate inside signal.band_bpm",
            "§III-E",
            Reason.NO_RATE,
            "The SQI accepted the window, but no estimate fell inside the band.",
            setting="signal.band_bpm",
        ),
        Gate(
            "subharmonic",
            "the spectrum's power at f/2 and f/3 (peaks of their own) against the dominant "
            "peak's; the value is the divisor applied (1: none)",
            "more than rate.harmonic_power_ratio of the peak's power moves the rate",
            "§III-E",
            None,
            "Corrects a rate read at a harmonic of the breath; never rejects.",
            kind=CORRECT,
            setting="rate.harmonic_power_ratio",
        ),
        Gate(
            "cross_window",
            "the rate against the median of the last accepted windows' rates; the value is "
            "the divisor applied (1: none)",
            "within rate.cross_window_tolerance of 2× or 3× that median, with "
            "rate.cross_window_support of the peak's power at the subharmonic",
            "§III-E",
            None,
            "Corrects a ≈2× or ≈3× outlier against the windows before; never rejects.",
            kind=CORRECT,
            setting="rate.cross_window_tolerance",
        ),
        Gate(
            "noise_floor",
            "in-band power over the noise floor, the median of the top-k blocks where it "
            "stands highest (rrmon.breathing.amplitude.signal_to_noise)",
            "at least 1: more than noise alone puts there",
            "rrmon.breathing.amplitude (the floor is read above the band)",
            Reason.NOISE_FLOOR,
            "A periodicity with less in-band power than noise alone is no breath.",
        ),
        Gate(
            "slower_motion",
            "the unfiltered spectrum from SLOWEST_BPM up to a resolution below the rate: "
            "its highest power over the power at the rate",
            "below 1: nothing slower moves the chest as much as the rate",
            "postural sway is broadband, mostly below 0.5 Hz (Prieto et al., IEEE Trans. "
            "BME 43(9), 1996); rrmon.signal.rate.slower_dominant",
            Reason.SLOWER_MOTION,
            "A band-pass over a spectrum that falls with frequency makes a peak at its "
            "lower edge: sway, drift or breathing below the band come out of the filter "
            "as a rate near 8–11 BPM. Breathing is the chest's strongest slow rhythm.",
        ),
        Gate(
            "displacement_noise",
            "in the chest's displacement, in-band power over the noise floor, where the "
            "window's rate comes from intensity and breathing at the low end of the normal "
            "range (LOW_NORMAL_MM) would show in the displacement",
            "above breathing.floor_ratio",
            "rrmon.breathing.presence (floor_ratio), rrmon.breathing.detectability "
            "(LOW_NORMAL_MM); Droitcour et al., IEEE Trans. MTT 52(3), 2004",
            Reason.NOISE_FLOOR,
            "Breathing moves the chest: where the displacement would show it and stays in "
            "its noise, the intensity's rhythm is sway, shading or light.",
            setting="breathing.floor_ratio",
        ),
    ),
)


def setting_value(profile: Profile, path: str) -> str:
    """The value of the setting ``path`` (``section.field``) in ``profile``, as text;
    the thresholds of Table III per modality."""
    section, name = path.split(".")
    if section == "thresholds":
        return ", ".join(
            f"{m} {getattr(profile.thresholds_for(Modality(m)), name):g}"
            for m in profile.modalities
        )
    value = getattr(getattr(profile, section), name)
    return " – ".join(f"{v:g}" for v in value) if isinstance(value, tuple) else f"{value:g}"


def fields(gate: Gate, profile: Profile | None = None) -> tuple[tuple[str, str], ...]:
    """A gate's entry as (label, text): what it gives, what it reads, its threshold (with
    the value in ``profile``, the generic one by default) and the threshold's source."""
    profile = profile or load_profile()
    limit = gate.threshold
    if gate.setting is not None:
        value = setting_value(profile, gate.setting)
        limit += f" ({profile.platform} profile: {gate.setting} = {value})"
    return (
        ("gives", gives(gate)),
        ("reads", gate.reads),
        ("threshold", limit),
        ("source", gate.source),
    )


def gives(gate: Gate, code: str = "{}", short: bool = False) -> str:
    """What a gate's failure gives: its reason (formatted with ``code``), and whether it
    rejects the window (in a word where ``short``)."""
    if gate.reason is None:
        return "(correction)" if short else "no reason: it corrects the rate, never rejects"
    reason = code.format(gate.reason)
    if gate.kind == NOTE:
        return f"{reason} (note)" if short else f"{reason}, a note on an unknown verdict"
    return reason if short else f"{reason}: the window gives no rate"


def markdown() -> str:
    """``docs/reasons.md``: the table of gates and every entry, generated from ``GATES``."""
    profile = load_profile()
    out = [
        "# Why a window gives no rate",
        "",
        "<!-- generated from rrmon.breathing.gates.GATES: python -m rrmon.breathing.gates"
        " > docs/reasons.md (tests/test_gates.py checks that it is current) -->",
        "",
        "Every window passes the gates below, in this order. Where several fail, the first "
        "gives the window's `reason` in the report (`windows[].reason`); a window that "
        "fails none is accepted and gives a rate. Each window's `windows[].gates` lists "
        "the gates it reached, in this order, as `{gate, passed, value, threshold}`: the "
        "value seen and the threshold it was compared with. After a failure in a chain "
        "(the sample gates, the SQI's, the rate's) the gates that need what it did not "
        "give are not reached, and not listed. *Note* gates never reject: they say why a "
        "verdict is `unknown` (`windows[].breathing_note`); *correction* gates correct "
        "the rate. `rrmon explain REASON` prints the entries of one reason, `rrmon "
        "explain` lists them all. Thresholds are those of the "
        f"{profile.platform} profile (`src/rrmon/profiles/{profile.platform}.yaml`).",
        "",
        "| # | gate | gives | threshold |",
        "|---|---|---|---|",
    ]
    for i, g in enumerate(GATES, 1):
        limit = _code(dict(fields(g, profile))["threshold"])
        out.append(f"| {i} | [{g.name}](#{g.name}) | {gives(g, '`{}`', True)} | {limit} |")
    out += ["", "## By reason", ""]
    for r in Reason:
        names = ", ".join(f"[{g.name}](#{g.name})" for g in GATES.giving(r))
        out.append(f"- `{r}`: {names}")
    out += ["", "## The gates"]
    for g in GATES:
        out += ["", f"### {g.name}", "", _code(g.doc), ""]
        entry = {k: _code(v) for k, v in fields(g, profile)} | {"gives": gives(g, "`{}`")}
        out += [f"- **{label}:** {text}" for label, text in entry.items()]
    return "\n".join(out) + "\n"


def _code(text: str) -> str:
    """``text`` with its settings, modules, files and constants set as code."""
    return _CODE.sub(lambda m: f"`{m.group(0)}`", text)


if __name__ == "__main__":
    print(markdown(), end="")
