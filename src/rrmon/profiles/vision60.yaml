# Platform B: Ghost Robotics Vision 60, Jetson Xavier (paper Table I).
# Cameras: RGB 960x540@20, low-light 960x540@30 (0.0001 lux).
platform: vision60
description: "Ghost Robotics Vision 60 (Platform B): RGB, low-light"
modalities: [rgb, lowlight]
selection:
  dim: lowlight     # paper §III-A: low-light camera for all sub-threshold conditions
  dark: lowlight
thresholds:         # paper Table III
  rgb: {sqi_min: 0.25, flatness_max: 0.75, prominence_min: 2.0}
  lowlight: {sqi_min: 0.25, flatness_max: 0.88, prominence_min: 1.5}
