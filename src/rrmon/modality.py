"""Brightness-adaptive modality selection (paper §III-A).

B is the mean gray level (0–255) of the initial detection frame. ``B > 60`` selects RGB
on every platform; otherwise the platform's profile decides: SPOT uses NIR in dim scenes
and thermal in near-complete darkness, Vision 60 its low-light camera, Husky A300 its
only (RGB) camera. A preferred camera that was not supplied falls back to the next
available one, in the order low-light, NIR, thermal, RGB.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

from rrmon.config import Modality, Profile, Selection

_FALLBACK = (Modality.LOWLIGHT, Modality.NIR, Modality.THERMAL, Modality.RGB)


@dataclass(frozen=True, slots=True)
class ModalityChoice:
    """The modality that runs, the brightness it was chosen from, and why."""

    modality: Modality
    brightness: float | None
    reason: str


def _preferred(b: float, sel: Selection) -> tuple[Modality | None, str]:
    if b > sel.rgb_min_brightness:
        return Modality.RGB, f"B={b:.1f} > {sel.rgb_min_brightness:g}: RGB"
    if b <= sel.dark_max_brightness and sel.dark is not None:
        return sel.dark, (
            f"B={b:.1f} <= {sel.dark_max_brightness:g} (near-complete darkness): {sel.dark}"
        )
    if sel.dim is not None:
        return sel.dim, f"B={b:.1f} <= {sel.rgb_min_brightness:g} (dim): {sel.dim}"
    return None, f"B={b:.1f} <= {sel.rgb_min_brightness:g} but the platform has no other camera"


def select_modality(
    brightness: float, profile: Profile, available: Collection[Modality]
) -> ModalityChoice:
    """Choose among the ``available`` cameras from the brightness B (paper §III-A)."""
    usable = [m for m in profile.modalities if m in available]
    if not usable:
        usable = list(available)
    want, why = _preferred(brightness, profile.selection)
    if want in usable:
        return ModalityChoice(want, brightness, f"{why} (platform {profile.platform})")
    for m in _FALLBACK:
        if m in usable:
            lacking = f"no {want} input; " if want is not None else ""
            return ModalityChoice(
                m, brightness, f"{why}; {lacking}using {m} (platform {profile.platform})"
            )
    raise AssertionError("select_modality needs at least one available modality")


def switch_modality(
    current: Modality, brightness: float, profile: Profile, available: Collection[Modality]
) -> ModalityChoice | None:
    """Live re-selection with hysteresis; None while the current choice should stay.

    Beyond the paper: brightness must cross the threshold by ``selection.hysteresis``
    before the monitor switches, so flicker near B = 60 does not toggle cameras.
    """
    sel = profile.selection
    h = sel.hysteresis
    for shifted in (brightness - h, brightness + h):
        # both shifted readings must agree on a different camera
        if select_modality(shifted, profile, available).modality == current:
            return None
    choice = select_modality(brightness, profile, available)
    return choice if choice.modality != current else None
