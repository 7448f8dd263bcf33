# Sweet pepper (Capsicum annuum). Sizes from the design brief (Sec. 3), which takes them from
# the paper's reference code; completer_defaults: the decision records named beside each.
name: sweet_pepper
description: sweet pepper (Capsicum annuum), greenhouse rows
radius_bound_m: 0.08
clamp_distance_m: 0.1
mesh_resolution_m: 0.002  # decision 013
height_range_m: [0.060, 0.120]
diameter_range_m: [0.040, 0.120]
plausible_scale_factors: [0.85, 1.15]  # decision 017
admissible_scale_factors: [0.75, 1.25]  # decision 017
max_tilt_deg: 60.0  # design brief Sec. 3
segmenter_classes: [sweet_pepper, pepper, bell_pepper, capsicum]
density_kg_m3: null
completer_defaults:
  surface_huber_m: 0.005  # decision 013
  latent_weight: 3.0e-5  # decision 010
  relative_decrease_tolerance: 0.01  # decision 011
  hypothesis_iterations: 2  # decision 011
  restart_below_coverage: 0.2  # decision 027
