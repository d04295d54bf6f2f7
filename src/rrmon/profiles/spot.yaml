# Platform A: Boston Dynamics SPOT, Jetson Orin AGX (paper Table I).
# Cameras: RGB 1920x1080@30, FLIR C5 thermal 640x480@10, NIR 1920x1080@30 with six 850 nm LEDs.
platform: spot
description: "Boston Dynamics SPOT (Platform A): RGB, NIR, thermal"
modalities: [rgb, nir, thermal]
selection:
  dim: nir          # paper §III-A: NIR in dim scenes (effective to 6 m)
  dark: thermal     # paper §III-A: thermal in near-complete darkness
thresholds:         # paper Table III
  rgb: {sqi_min: 0.25, flatness_max: 0.75, prominence_min: 1.5}
  nir: {sqi_min: 0.25, flatness_max: 0.85, prominence_min: 1.5}
  thermal: {sqi_min: 0.20, flatness_max: 0.85, prominence_min: 1.5}
