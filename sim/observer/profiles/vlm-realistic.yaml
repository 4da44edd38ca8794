# A realistic simulated VLM (issue #14 item 1): errors correlated across steps through latent states
# per (object, viewpoint cell), category-mates meeting category-level cues, localisation errors growing
# as objects shrink, recall from pixel size and contrast at the VLM's image width, persistent
# look-alike hallucinations, band errors for every size class and a paraphrased, incomplete cue.
# Every number and its source: vlm-realistic.md beside this file. The benchmark's default profile.
name: vlm-realistic
description: >-
  A VLM whose mistakes repeat from similar viewpoints, that claims other instances of the target's
  category and look-alikes, resolves objects only from about one vision patch up, localises small
  objects loosely, misjudges distance bands and writes its own, imperfect target cue.

detection:                       # ramp fields unused under realism (realism.recall decides); kept as vlm-default
  min_size_deg: 0.5
  full_size_deg: 4.0
  max_probability: 0.9
  scale_by_visible_fraction: true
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
  jitter_px: 0                   # realism.localisation moves the point instead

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

realism:
  recall:
    image_width_px: 512          # CameraConfig.rgb_size: the image a VLM would be given
    min_px: 4                    # under ~1/3 of a 14 px vision patch: never resolved
    mid_px: 16                   # half recall at about one patch (Qwen2.5-VL patch 14 px)
    scale_px: 4
    max_probability: 0.85        # a large, clear object is still missed in 15 % of views
    low_contrast_factor: 0.5     # an object as bright as its ground: half the recall
    full_contrast: 0.2
  latent:
    bearing_sector_deg: 45
    range_edges_m: [10.0, 20.0, 40.0, 80.0]
    persistence: 0.8             # 80 % of views repeat their cell's judgement
  lookalikes:
    category_mate_probability: 0.6
    confuser_probability: 0.3    # as vlm-default's per-view confuser rate (0.05 + 0.25)
    shape_colour_probability: 0.08
    confuser_cues_met_probability: 0.2   # as vlm-default (cues unmet in 80 %)
  attributes:
    max_cues: 2
    error_probability: 0.2
  localisation:
    base_sigma: 0.03
    small_px: 16.0
    sigma_at_small: 0.14         # sigma 0.17 at 16 px (IoU ~0.6), 0.31 at 8 px, 0.06 at 72 px (IoU ~0.83)
    max_sigma: 0.5
    neighbour_probability: 0.1
    neighbour_radius: 0.1
  band_errors:
    probability: 0.25
    nearer_share: 0.6
  cue_text:
    keep_probability: 0.75
    wrong_attribute_probability: 0.15
