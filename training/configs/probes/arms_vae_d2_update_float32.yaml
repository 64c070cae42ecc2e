# Probe: does a bfloat16 update (update_precision) learn as the float32 one does, per env step?
# The sweep arm vae_d2 (seed 0) to 4.5 M env steps, where lifting begins; this file and its twin
# (arms_vae_d2_update_{float32,bfloat16}.yaml) differ only in update_precision.
#   python -m training.train --config training/configs/probes/arms_vae_d2_update_float32.yaml \
#       --run-dir runs/probes/arms_vae_d2_update_float32
base: ../arms/vae_d2.yaml
total_env_steps: 4505600          # 550 iterations
update_precision: float32
