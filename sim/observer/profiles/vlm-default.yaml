# Default error profile of the simulated VLM observer.
# Fixed by the issue that defines the observer; never tune it toward any method.
name: vlm-default
description: >-
  A VLM that detects the target with a probability rising with apparent size and visibility, claims
  look-alike confusers, mistakes mostly hidden targets for components, reports supportive contexts as
  weak matches, judges distance from apparent size (too near for big targets) and hallucinates rarely.

detection:
  min_size_deg: 0.5              # never detected below 0.5 deg apparent size
  full_size_deg: 4.0             # linear ramp up to 4 deg ...
  max_probability: 0.9           # ... reaching 0.9 at 4 deg and above
  scale_by_visible_fraction: true  # times the visible fraction of the object
  min_visible_fraction: 0.0
  exact_share: 0.6               # exact 60 %, strong_semantic 40 % of detections
  confidence: [0.6, 0.95]
  cues_met_probability: 0.85     # core cues met in 85 % of detections with >= half of the object visible
  cues_met_probability_partial: 0.4  # the lower rate when less than half of the object is visible
  cue_visible_fraction: 0.5

component:
  below_visible_fraction: 0.3    # target less than 30 % visible ...
  probability: 0.5               # ... is claimed with role component in 50 % of claims

confusers:
  min_size_deg: 1.0              # confusers claimable when visible at >= 1 deg
  exact_probability: 0.05        # exact in 5 % of views
  strong_probability: 0.25       # strong_semantic in 25 % of views
  confidence: [0.5, 0.85]
  cues_unmet_probability: 0.8    # core cues unmet in 80 % of confuser claims
  same_category: true            # other instances of the target's category look alike too

context:
  weak_probability: 0.5          # weak_contextual in 50 % of views with a supportive context
  confidence: [0.3, 0.6]

band:
  source: apparent_size
  bands:
    near_m: [0.0, 15.0]
    mid_m: [15.0, 40.0]
    far_m: [40.0, 100.0]
  typical_diameter_m:            # size-class prior: median bounding-extent diameter of the
    small: 2.0                   # catalogue's instances per class (sim.world.catalogue)
    mid: 5.7
    big: 14.0
  big_too_near_probability: 0.4  # big targets: one band too near in 40 % of claims
  scenery_size_class:
    building: big
    tree: mid

hallucination:
  probability: 0.02              # a hallucinated strong_semantic claim in 2 % of views
  confidence: [0.5, 0.8]
  box_size: [0.03, 0.15]
  cues_met_probability: 0.2

cues:
  unmet_keep_probability: 0.5

pointing:
  jitter_px: 2

listing:
  min_visible_deg: 1.0

similarity:
  base: 0.15
  target_gain: 0.7
  confuser_level: 0.3
  context_level: 0.15
  saturation_deg: 20.0
  noise_sd: 0.05

visibility:
  samples_per_object: 200
  depth_tolerance_m: 0.3
  depth_tolerance_fraction: 0.03
