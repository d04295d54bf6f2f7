# Platform C: Clearpath Husky A300, x86 + RTX 4060 Ti (paper Table I).
# Camera: OAK-D Pro W RGB 1334x1008@15. RGB regardless of brightness (paper §III-A).
platform: husky
description: "Clearpath Husky A300 (Platform C): RGB only"
modalities: [rgb]
thresholds:         # paper Table III
  rgb: {sqi_min: 0.25, flatness_max: 0.75, prominence_min: 2.0}
