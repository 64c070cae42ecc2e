# Parameters of the tog graph (ros2 run tog_sim bringup --params-file ...).
# All nodes run on sim time (/clock from the sim node).
/**:
  ros__parameters:
    env_config: ""            # EnvConfig YAML shared by sim and osc; empty = defaults (must match the policy's)
sim:
  ros__parameters:
    mode: lockstep            # lockstep (deterministic) | realtime
    real_time_factor: 1.0     # realtime mode: sim seconds per wall second
    republish_period_s: 0.1   # lockstep: republish the state while waiting for commands
osc:
  ros__parameters:
    max_linear_m_s: 2.0       # twists faster than this are rejected (the arm holds)
    max_angular_rad_s: 20.0
synergy_decoder:
  ros__parameters:
    kind: vae
    latent_dim: 2
    artifact: ""              # empty = the default artifact for kind and latent_dim
    expected_sha256: ""       # empty = accept the artifact found
