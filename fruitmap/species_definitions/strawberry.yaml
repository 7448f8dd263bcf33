# Strawberry (Fragaria x ananassa). Sizes from the design brief (Sec. 3), which takes them from
# the paper's reference code; completer_defaults: the decision records named beside each.
name: strawberry
description: strawberry (Fragaria x ananassa), table-top rows
radius_bound_m: 0.04
clamp_distance_m: 0.05
mesh_resolution_m: 0.001  # decision 013
height_range_m: [0.020, 0.050]
diameter_range_m: [0.015, 0.055]
plausible_scale_factors: [0.85, 1.15]  # decision 017
admissible_scale_factors: [0.75, 1.25]  # decision 017
max_tilt_deg: 60.0  # design brief Sec. 3
segmenter_classes: [strawberry]
density_kg_m3: null
completer_defaults:
  surface_huber_m: 0.003  # decision 013
  latent_weight: 2.0e-4  # decision 010
  view_consistency: true  # decision 014
  restart_below_coverage: 0.4  # decision 012
