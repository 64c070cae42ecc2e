control_hz: 25.0
episode_s: 5.0
physics:
  timestep_s: 0.005
  integrator: implicitfast
  cone: pyramidal
  solver: Newton
  iterations: 20
  ls_iterations: 8
  sleep: true
  object_friction: 1.0
  finger_kp_nm_per_rad: 3.0
  finger_kv_nms_per_rad: 0.1
  finger_force_limit_nm: 1.5
  wrist_kp_nm_per_rad: 30.0
  contact_timeconst_s: 0.01
  contact_impedance:
  - 0.95
  - 0.99
  - 0.001
  objects_at_rest: true
osc:
  kp_position: 150.0
  kp_orientation: 150.0
  damping_ratio: 1.0
  kp_null: 10.0
  null_damping_ratio: 1.0
  lambda_regularization: 0.0001
reward:
  fingertips_to_target: 2.0
  palm_to_target: 2.0
  object_height: 40.0
  lifted: 10.0
  palm_down: 0.5
  height_cap_m: 0.3
  height_requires_touch: true
  height_requires_grasp: true
  height_requires_clearance: true
  lift_requires_intent: true
  grasp: 2.0
hand_action_mode: vae
stand_in_latent_dim: 2
action_position_scale_m: 0.05
action_rotation_scale_rad: 0.25
object_position_noise_m: 0.02
object_yaw_noise_rad: 0.3
observation: paper
observe_object_category: true
observe_intent_target: false
observe_object_height_above_rest: false
targets_path: package://tog_synergy/artifacts/targets.json
lift_threshold_m: 0.245
success_hold_s: 0.5
divergence_penetration_m: 0.02
divergence_qvel: 100.0
randomization:
  profile: robust_perception
  object_mass_scale:
  - 0.6
  - 1.7
  friction_scale:
  - 0.5
  - 1.5
  finger_kp_scale:
  - 0.75
  - 1.5
  finger_damping_scale:
  - 0.5
  - 2.0
  arm_damping_scale:
  - 0.3
  - 3.0
  spawn_xy_range_m: 0.13
  spawn_yaw_range_rad: 0.22
  arm_start_noise_rad: 0.05
  observation_noise_std: 0.002
  action_noise_std: 0.05
  perception_position_bias_m: 0.005
  perception_rotation_bias_rad: 0.03490658503988659
  perception_position_noise_m: 0.005
  perception_rotation_noise_rad: 0.05235987755982989
  perception_max_latency_steps: 4
  perception_dropout_rate: 0.02
  perception_dropout_max_steps: 5
start_curriculum:
  pregrasp_fraction: 0.6
  anneal_env_steps: 3000000
  anneal_start_env_steps: 12083200
  object_scale:
    hammer: 0.3
    flashlight: 1.5
    light_bulb: 1.0
  cell_scale:
    light_bulb/handoff: 1.5
  height_range_m:
  - 0.0
  - 0.05
  position_noise_m: 0.01
  yaw_noise_rad: 0.15
  aim: part_grasp
  cell_weights:
    light_bulb/handoff: 3.0
