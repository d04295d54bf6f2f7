# The paper's own method, for reproducing its tables (issue 31, item 3): `--config paper`
# over any platform's profile (whose Table III thresholds it keeps). What rrmon adds
# beyond the paper is switched off where a switch exists (docs/method.md, "Where rrmon
# departs from the paper"): the window is judged by the paper's gates alone, on the
# single strongest signal's spectrum, from the chest's intensity on the paper's 8x8 grid,
# the subject found once in the upright frame; no breathing or apnea rule, no camera
# motion compensation, no heart rate. What has no switch stays as rrmon does it:
# per-window filtering (a live monitor cannot filter the whole recording), the rate's
# majority vote and the cross-window check, the dominant peak taken as a spectral peak.
signal:
  layout: paper
  selection: energy
  measure: intensity
  background_components: 0
sqi:
  spectrum: top1
  min_coverage: 0
  gates: paper
breathing:
  gate: false
ego:
  enabled: false
pose:
  passes: [upright]
  redetect_s: 0
pulse:
  enabled: false
rate:
  ok_tolerance_bpm: 15.0   # the paper states no interval: every rated session is ok
