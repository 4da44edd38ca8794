# vlm-realistic made harsher, for the benchmark's sensitivity table only (issue #14 item 6): every
# failure mode about half again as frequent or as large. These numbers have no source of their own;
# they bracket vlm-realistic's sourced ones (vlm-realistic.md) from the pessimistic side.
extends: vlm-realistic
name: vlm-harsh
description: >-
  vlm-realistic with lower recall, more persistent mistakes, more look-alikes and hallucinations,
  looser localisation, more band errors and a less faithful cue.

hallucination:
  probability: 0.03              # 2 % -> 3 % of views

realism:
  recall:
    mid_px: 24                   # half recall at about 1.7 patches instead of one
    max_probability: 0.75        # 85 % -> 75 %
  latent:
    persistence: 0.9             # 80 % -> 90 % of views repeat their cell's judgement
  lookalikes:
    category_mate_probability: 0.8
    confuser_probability: 0.45
    shape_colour_probability: 0.12
    confuser_cues_met_probability: 0.3
  attributes:
    error_probability: 0.3
  localisation:
    sigma_at_small: 0.21
    neighbour_probability: 0.15
  band_errors:
    probability: 0.375
  cue_text:
    keep_probability: 0.6
    wrong_attribute_probability: 0.22
