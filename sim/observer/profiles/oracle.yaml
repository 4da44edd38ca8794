# Debugging oracle: no errors. The true target is detected whenever it is >= 0.5 deg and >= 10 %
# visible, always as an exact match with every verification cue met and the correct (true-range) band.
name: oracle
description: >-
  Error-free observer for debugging: detects the true target whenever it is at least 0.5 deg and 10 %
  visible, exact, all cues met, true-range band; never claims confusers, never hallucinates.

detection:
  min_size_deg: 0.5
  full_size_deg: 0.5
  max_probability: 1.0
  scale_by_visible_fraction: false
  min_visible_fraction: 0.1
  exact_share: 1.0
  confidence: [1.0, 1.0]
  cues_met_probability: 1.0
  cues_met_probability_partial: 1.0
  cue_visible_fraction: 0.0

component:
  below_visible_fraction: 0.0
  probability: 0.0

confusers:
  min_size_deg: 1.0
  exact_probability: 0.0
  strong_probability: 0.0
  confidence: [0.0, 0.0]
  cues_unmet_probability: 0.0
  same_category: false

context:
  weak_probability: 1.0
  confidence: [0.5, 0.5]

band:
  source: true_range
  bands:
    near_m: [0.0, 15.0]
    mid_m: [15.0, 40.0]
    far_m: [40.0, 100.0]
  typical_diameter_m:            # unused with source true_range; same prior as vlm-default
    small: 2.0
    mid: 5.7
    big: 14.0
  big_too_near_probability: 0.0
  scenery_size_class:
    building: big
    tree: mid

hallucination:
  probability: 0.0
  confidence: [0.0, 0.0]
  box_size: [0.03, 0.15]
  cues_met_probability: 0.0

cues:
  unmet_keep_probability: 0.5

pointing:
  jitter_px: 0

listing:
  min_visible_deg: 1.0

similarity:
  base: 0.15
  target_gain: 0.7
  confuser_level: 0.3
  context_level: 0.15
  saturation_deg: 20.0
  noise_sd: 0.0

visibility:
  samples_per_object: 200
  depth_tolerance_m: 0.3
  depth_tolerance_fraction: 0.03
