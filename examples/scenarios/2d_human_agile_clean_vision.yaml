# 2d_human_agile with clean vision: the same hand, base, nut and arm, and a pose pipeline
# without noise or dropped frames at the camera's highest rate (120 Hz), keeping the
# scenario's 80 ms capture-to-availability latency. Not a cell anyone has; a bound: what a
# method loses to the vision's latency alone, and, swept one field at a time
# (docs/control.md, VFAL+, "What clean vision would give"), to its rate and its noise.
name: 2d_human_agile_clean_vision
description: 2d_human_agile with noise-free, drop-free 120 Hz pose estimates at the scenario's 80 ms latency.
base:
  kind: human_2d
  human:
    speed_rms_mm_s: 40.0
    correlation_time_s: 0.5
nut:
  kind: cylinder
camera:
  rate_hz: 120.0
vision:
  latency_s: 0.08
  position_noise_mm: 0.0
  rotation_noise_deg: 0.0
  dropout_probability: 0.0
