# The DARPA Triage Challenge (issue 31, item 3): the generic rig below, with a rate `ok`
# only within the challenge's 3 BPM (rate.ok_tolerance_bpm; the other profiles: 2 BPM).
# Any robot or camera rig. RGB uses the moderately relaxed Platform B&C gates (an unknown
# camera is not assumed to be as clean as SPOT's); the other modalities use the paper's.
# Below the RGB brightness threshold the low-light camera is preferred when one is given,
# thermal in near-complete darkness; a missing camera falls back to the next available.
platform: dtc
description: "DARPA Triage Challenge: a generic rig, ok within the challenge's 3 BPM"
modalities: [rgb, nir, thermal, lowlight]
selection:
  dim: lowlight
  dark: thermal
thresholds:         # paper Table III
  rgb: {sqi_min: 0.25, flatness_max: 0.75, prominence_min: 2.0}
  nir: {sqi_min: 0.25, flatness_max: 0.85, prominence_min: 1.5}
  thermal: {sqi_min: 0.20, flatness_max: 0.85, prominence_min: 1.5}
  lowlight: {sqi_min: 0.25, flatness_max: 0.88, prominence_min: 1.5}
rate:
  ok_tolerance_bpm: 3.0   # the challenge scores a rate within 3 BPM
