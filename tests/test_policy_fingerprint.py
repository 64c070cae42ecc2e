"""The grasp fingerprint names what a policy depends on; a changed gain or scale is refused by name."""

import dataclasses

import pytest

from tog_policy.checkpoint import FingerprintMismatch, check_fingerprint
from tog_policy.fingerprint import grasp_fingerprint

env_module = pytest.importorskip("tog_sim.env")
LAYOUT = [("arm_qpos", slice(0, 7))]
ACTIONS = [("palm_displacement_position", slice(0, 3)), ("synergy_latent", slice(3, 5))]


def test_fields_and_refusal():
    cfg = env_module.EnvConfig(hand_action_mode="vae")
    fp = grasp_fingerprint(cfg, None, LAYOUT, ACTIONS)
    for key in ("mjcf_sha256", "physics_timestep_s", "substeps", "control_hz", "episode_s", "osc.kp_position",
                "action_position_scale_m", "action_rotation_scale_rad", "synergy_sha256", "observation_layout"):
        assert key in fp, key
    assert fp["synergy_sha256"].startswith("stand-in")
    assert fp == grasp_fingerprint(cfg, None, LAYOUT, ACTIONS)
    stiffer = dataclasses.replace(cfg, osc=dataclasses.replace(cfg.osc, kp_position=cfg.osc.kp_position * 2))
    with pytest.raises(FingerprintMismatch, match="osc.kp_position") as err:
        check_fingerprint(fp, grasp_fingerprint(stiffer, None, LAYOUT, ACTIONS))
    assert list(err.value.fields) == ["osc.kp_position"]
    finer = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, timestep_s=0.002), control_hz=50.0)
    with pytest.raises(FingerprintMismatch, match="mjcf_sha256|physics_timestep_s"):
        check_fingerprint(fp, grasp_fingerprint(finer, None, LAYOUT, ACTIONS))
