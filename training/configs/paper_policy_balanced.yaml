# The paper's policy: PPO without demonstrations, the paper's observation (no grasp point: only the
# intent one-hot tells the policy where to grasp), objects spawned at rest, the robust domain
# randomization plus a camera-grade object pose estimate (tog_sim.randomization.PERCEPTION).
# Standalone: every value that differs from the code's defaults is here.
#   make train CONFIG=training/configs/paper_policy_balanced.yaml RUN=runs/paper_policy_balanced
# paper_policy.yaml's recipe with the bulb's handoff (the cell that lags) drawn 3 times as often from
# the second stage on instead of the fourth, and best/ chosen by the worst cell's validation.
# What helps PPO here, each switched below: the reach terms guide the hand to the intent's target
# (the reward may read it; the actor does not), a grasp gate on the height reward, a start-state
# curriculum (a share of episodes starts with the open hand above the scripted grasp's centre for the
# intent's part, by IK) annealed to 0,
# a separate critic that reads privileged state (contacts, object twist, the grasp point), and
# three stages switched by env steps (docs/decisions.md tells why each was added).
env_kind: grasp
seed: 0
num_envs: 256
physics_threads: 2
torch_threads: 1
update_torch_threads: 2           # the update runs while the physics threads idle: 1.15x env steps/s (bench_train)
total_env_steps: 30000000
max_wall_time_s: 10800
checkpoint_every: 25
keep_checkpoints: 3
validation_every: 25
validation_select: worst_cell     # the per-cell bar (every cell >= 0.80) decides which checkpoint ships
validation_trials: 180            # 30 per object x intent cell, validation seeds (never evaluation seeds)
validation_envs: 180
stagger_episode_starts: true
demos:
  source: none
env:
  observation: paper
  physics:
    objects_at_rest: true
  hand_action_mode: vae
  stand_in_latent_dim: 2
  observe_object_category: true
  targets_path: package://tog_synergy/artifacts/targets.json   # k-means grasp targets (synergy pipeline)
  reward:
    fingertips_to_target: 2.0     # authors 15: reach is a guide, not the goal
    palm_to_target: 2.0           # authors 25
    grasp: 2.0                    # thumb and at least one other finger on the object
    object_height: 40.0           # per metre of lift, capped at 0.30 m
    height_requires_touch: true
    height_requires_grasp: true   # no height reward for pressing or tipping the object
    lifted: 10.0
    palm_down: 0.5
  start_curriculum:
    pregrasp_fraction: 0.6
    anneal_env_steps: 10000000
    aim: part_grasp               # above the scripted grasp's centre: above the target the palm rests on the flashlight's head
  randomization:
    profile: robust_perception
network:
  init_log_std: -0.7              # std 0.5 at the start
  critic: separate                # the critic's own trunk: value gradients never move the actor's features
  critic_inputs: privileged       # asymmetric actor-critic: the critic also reads env.privileged_observation()
stages:
  - from_env_steps: 5939200       # height reward only clear of the table (no pushing the object up an edge)
    env:
      reward:
        height_requires_clearance: true
  - from_env_steps: 10444800      # lift terms only when the grasp point is the intent's; curriculum aimed per object
    env:
      reward:
        lift_requires_intent: true
      start_curriculum:
        pregrasp_fraction: 0.6
        anneal_start_env_steps: 10543104
        anneal_env_steps: 5000000
        height_range_m: [0.03, 0.08]
        object_scale:
          hammer: 0.3
          flashlight: 1.5
          light_bulb: 1.0
        cell_scale:
          light_bulb/handoff: 1.5     # lifted by the glass whatever the intent without it
        cell_weights:
          light_bulb/handoff: 3.0     # the cell that lags gets 3/8 of the episodes
  - from_env_steps: 12083200      # pre-grasp starts down to the target's height, where the flashlight is lifted
    env:
      start_curriculum:
        anneal_start_env_steps: 12083200
        anneal_env_steps: 3000000
        height_range_m: [0.0, 0.05]
