"""Agreement between estimated and reference rates (respiratory and heart rate).

MAE, RMSE, Pearson r and the Bland–Altman bias with 95 % limits of agreement
(bias ± 1.96·SD of the differences), the metrics the rPPG literature reports by default.
The paper itself validates against its breathing protocol only (§IV); these are for
studies with a reference (belt, simulator truth or a manifest value).

``dtc_score``: the DARPA Triage Challenge's scoring of a heart rate, +1 for a reported
rate within ``DTC_TOLERANCE_BPM`` (5 BPM) of the truth, −1 for one outside, 0 for one
left out (``rrmon.pulse.aggregate``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import pearsonr

from rrmon.pulse.aggregate import DTC_TOLERANCE_BPM

LOA_Z = 1.96  # two-sided 95 % limits of agreement


@dataclass(frozen=True, slots=True)
class Agreement:
    """Agreement of ``n`` paired rates (BPM); None where ``n`` is too small."""

    n: int
    mae: float | None
    rmse: float | None
    pearson_r: float | None
    bias: float | None
    loa_low: float | None
    loa_high: float | None

    def as_row(self, nd: int = 2) -> dict[str, float | int | None]:
        """Rounded values for a table row."""
        return {k: (round(v, nd) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def agreement(estimate: np.ndarray, reference: np.ndarray) -> Agreement:
    """Agreement of paired rates; pairs with a missing value on either side are dropped.

    ``estimate`` and ``reference`` have shape (n,), in BPM. Pearson r needs three pairs
    and some spread in both; the limits of agreement need two pairs.
    """
    est = np.asarray(estimate, dtype=float)
    ref = np.asarray(reference, dtype=float)
    keep = np.isfinite(est) & np.isfinite(ref)
    est, ref = est[keep], ref[keep]
    n = int(est.size)
    if n == 0:
        return Agreement(0, None, None, None, None, None, None)
    diff = est - ref
    bias = float(diff.mean())
    sd = float(diff.std(ddof=1)) if n >= 2 else None
    r = None
    if n >= 3 and np.ptp(est) > 0 and np.ptp(ref) > 0:
        r = float(pearsonr(est, ref).statistic)
    return Agreement(
        n=n,
        mae=float(np.abs(diff).mean()),
        rmse=float(np.sqrt(np.mean(diff**2))),
        pearson_r=r,
        bias=bias,
        loa_low=None if sd is None else bias - LOA_Z * sd,
        loa_high=None if sd is None else bias + LOA_Z * sd,
    )


@dataclass(frozen=True, slots=True)
class DtcScore:
    """DTC scoring of ``n`` sessions with a reference: ``reported`` gave a rate, ``within``
    of them lay within the tolerance."""

    n: int
    reported: int
    within: int

    @property
    def points(self) -> int:
        """+1 per rate within the tolerance, −1 per rate outside, 0 per omission."""
        return self.within - (self.reported - self.within)


def dtc_score(
    estimate: np.ndarray, reference: np.ndarray, tolerance_bpm: float = DTC_TOLERANCE_BPM
) -> DtcScore:
    """DTC points of paired rates (BPM, shape (n,)); a missing (NaN) estimate is an
    omission, a pair without a reference is not scored. Within: ``|e − r| ≤ tolerance``.

    Examples
    --------
    >>> s = dtc_score(np.array([72.0, 90.0, np.nan]), np.array([70.0, 70.0, 70.0]))
    >>> s.n, s.reported, s.within, s.points
    (3, 2, 1, 0)
    """
    est = np.asarray(estimate, dtype=float)
    ref = np.asarray(reference, dtype=float)
    scored = np.isfinite(ref)
    est, ref = est[scored], ref[scored]
    within = np.abs(est - ref) <= tolerance_bpm  # an omission (NaN) is never within
    return DtcScore(int(ref.size), int(np.isfinite(est).sum()), int(within.sum()))
