"""Agreement between estimated and reference respiratory rates.

MAE, RMSE, Pearson r and the Bland–Altman bias with 95 % limits of agreement
(bias ± 1.96·SD of the differences), the metrics the rPPG literature reports by default.
The paper itself validates against its breathing protocol only (§IV); these are for
studies with a reference (belt, simulator truth or a manifest value).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import pearsonr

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
