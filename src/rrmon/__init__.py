"""rrmon: contactless respiratory-rate monitoring from robot cameras.

The pipeline follows Rampure et al., "Contactless Respiratory Monitoring on Heterogeneous
Mobile Robots" (paper §III): modality selection, keypoint-guided chest ROI, grid block
signals, Butterworth band-pass, SQI-gated sliding windows, harmonic disambiguation and an
SQI-weighted median.

Importing rrmon asks the BLAS behind numpy and scipy for one thread (issue 34), unless the
environment already says how many (``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``): rrmon's
matrices are small (a window is a few hundred samples by at most a few hundred blocks), and
a BLAS that spreads each over every core spends more time waking and synchronising its
threads than computing, the more so on a robot computer whose cores navigation and
perception share. A 376×48 SVD of a window's background blocks took 0.8 ms on one thread
and 30 ms on two busy cores; the whole analysis of a 70 s 720p15 video 10 CPU-seconds
instead of 16, with the same report (docs/speed.md). The variables take effect only
before numpy is first imported: ``python -m rrmon`` and the ``rrmon`` command import rrmon
first; a program that imports numpy before rrmon keeps its own setting.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
