# Parameters of the tog graph (ros2 run tog_bringup bringup --params-file ..., or launch/tog.launch.py).
# All nodes run on sim time (/clock from the sim node).
# env_config: the EnvConfig the sim and the osc share (the shipped policy's env); "" = EnvConfig defaults.
sim:
  ros__parameters:
    env_config: package://tog_sim/config/env.yaml
    mode: lockstep            # lockstep (deterministic) | realtime
    real_time_factor: 1.0     # realtime mode: sim seconds per wall second
    republish_period_s: 0.1   # lockstep: republish the state while waiting for commands
osc:
  ros__parameters:
    env_config: package://tog_sim/config/env.yaml
    twist_limit_factor: 1.5   # reject twists > 1.5 x the fastest the action scaling commands (the arm holds)
synergy_decoder:
  ros__parameters:
    kind: vae
    latent_dim: 2
    artifact: ""              # empty = the default artifact for kind and latent_dim
    expected_sha256: ""       # empty = accept the artifact found
