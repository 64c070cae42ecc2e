# The PCA d2 arm's one failing cell (task success 0 for the light bulb's handoff: it lifts
# the bulb by its use part whatever the intent; docs/results.md). Its stage 3 (the intent gate, the
# curriculum restarted) did not teach that cell in 7 M env steps. This probe is that stage 3 with the
# pre-grasp starts aimed at the failing cell: start_curriculum.cell_scale light_bulb/handoff x1.67,
# so every bulb-handoff episode starts at the pre-grasp pose above the handoff target at first
# (0.6 x 1.0 x 1.67, capped at 1), annealed to the nominal start over 2.5 M env steps.
# Warm start: ppo_pca_d2's best checkpoint (iteration 1175, 9,625,600 env steps, stage 2), the
# schedule restarting there; 3 M env steps more; no wall-time cap (the counter carries 9009 s).
# No demonstrations. Control: ppo_pca_d2's own stage 3 (training/runs_saved/ppo_pca_d2/metrics.csv,
# from 10,444,800 env steps).
# python -m training.train --config training/configs/probes/ppo_pca_d2_bulb_handoff_aimed.yaml --run-dir runs/probes/ppo_pca_d2_bulb_handoff_aimed
# Stage 1 plus the changes of stages 2 and 3 (../ppo_vae_d2_stage2.yaml, _stage3.yaml) and this probe's.
base: ../ppo_vae_d2_stage1.yaml
init_from: training/runs_saved/ppo_pca_d2/best
total_env_steps: 12625600
max_wall_time_s: 0
env:
  hand_action_mode: pca
  reward:
    height_requires_clearance: true
    lift_requires_intent: true
  start_curriculum:
    pregrasp_fraction: 0.6
    anneal_start_env_steps: 9625600
    anneal_env_steps: 2500000
    height_range_m: [0.03, 0.08]
    object_scale:
      hammer: 0.3
      flashlight: 1.5
      light_bulb: 1.0
    cell_scale:
      light_bulb/handoff: 1.67
