# Synergy pipeline config: the values the committed default artifacts (tog_synergy/artifacts/) were built with.
# Field meanings: tog_synergy/config.py (one docstring per field). Build: python -m training.synergy_pipeline --out runs/synergy --install
data_source: synthetic
contactpose_root: ''
generator:
  seed: 0
  n_participants: 50
  left_handed_participants:
  - 7
  - 23
  hand_length_mean_m: 0.185
  hand_length_std_m: 0.011
  contact_tolerance_m: 0.003
  fingertip_gap_m: 0.0015
  palm_gap_m: 0.002
  moving_fraction: 0.15
  two_handed_fraction: 0.08
  frames_per_recording: 3
  approach_tilt_std_rad: 0.2
  roll_std_rad: 0.25
  style_std: 0.06
  max_attempts: 600
  include_diversity_shapes: true
  placement:
    hammer:
      use:
        handle: 1.0
      handoff:
        head: 0.75
        handle: 0.25
    flashlight:
      use:
        body: 0.65
        head: 0.35
      handoff:
        head: 0.65
        body: 0.35
    light_bulb:
      use:
        glass: 0.65
        base: 0.35
      handoff:
        base: 0.65
        glass: 0.35
  part_grasp_types:
    hammer/handle:
      medium_wrap: 0.7
      lateral_pinch: 0.15
      tripod: 0.15
    hammer/head:
      medium_wrap: 0.35
      palmar_pinch: 0.25
      tripod: 0.25
      lateral_pinch: 0.15
    flashlight/body:
      medium_wrap: 0.45
      large_diameter: 0.25
      tripod: 0.15
      palmar_pinch: 0.15
    flashlight/head:
      large_diameter: 0.35
      precision_sphere: 0.25
      tripod: 0.25
      medium_wrap: 0.15
    light_bulb/glass:
      precision_sphere: 0.4
      tripod: 0.35
      palmar_pinch: 0.25
    light_bulb/base:
      palmar_pinch: 0.35
      tripod: 0.35
      lateral_pinch: 0.3
  family_grasp_types:
    thin_cylinder:
      palmar_pinch: 0.35
      lateral_pinch: 0.3
      tripod: 0.35
    medium_cylinder:
      medium_wrap: 0.5
      tripod: 0.25
      palmar_pinch: 0.25
    large_cylinder:
      large_diameter: 0.6
      precision_sphere: 0.2
      tripod: 0.2
    small_sphere:
      tripod: 0.5
      palmar_pinch: 0.5
    large_sphere:
      power_sphere: 0.55
      precision_sphere: 0.45
    box:
      medium_wrap: 0.3
      lateral_pinch: 0.2
      palmar_pinch: 0.25
      tripod: 0.25
vae:
  encoder_hidden:
  - 128
  - 128
  decoder_hidden:
  - 96
  epochs: 300
  batch_size: 128
  learning_rate: 0.002
  beta_max: 0.02
  beta_cycles: 4
  final_beta_fraction: 0.25
  conditional: false
  seed: 0
  latent_bound_quantile: 0.01
  latent_bound_margin: 0.1
pca:
  latent_bound_quantile: 0.01
  latent_bound_margin: 0.1
latent_dims:
- 1
- 2
- 3
- 4
- 5
conditional_latent_dims:
- 2
holdout_fraction: 0.2
split_seed: 0
kmeans_seed: 0
smoothness_grid_points: 10
torch_threads: 1
pregrasp_fraction: 0.1
pregrasp_flexion_max_rad: 0.15
pregrasp_seed: 0
