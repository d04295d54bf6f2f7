"""rrmon: contactless respiratory-rate monitoring from robot cameras.

The pipeline follows Rampure et al., "Contactless Respiratory Monitoring on Heterogeneous
Mobile Robots" (paper §III): modality selection, keypoint-guided chest ROI, grid block
signals, Butterworth band-pass, SQI-gated sliding windows, harmonic disambiguation and an
SQI-weighted median.
"""

__version__ = "0.1.0"
