"""Building the env a training config names, and what a checkpoint must remember about it.

Two env kinds share one interface (``BatchedGraspEnv``'s): ``grasp``, the MuJoCo simulation
(``tog_sim.env``), and ``toy``, the point-mass TEST ENV in ``training.toy_env``.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from tog_sim.config import PACKAGE_SCHEME, config_hash, load_config, to_dict
from tog_sim.constants import INTENTS

REPO = Path(__file__).resolve().parents[1]


def make_env(env_kind: str, env_overrides: dict, num_envs: int, num_threads: int = 2,
             synergy_path: str | None = None):
    """(env, env_config, decoder) for ``env_kind`` with the YAML ``env`` section applied."""
    if env_kind == "toy":
        from training.toy_env import ToyEnvConfig, ToyGraspEnv

        env_cfg = load_config(ToyEnvConfig, dict(env_overrides))
        return ToyGraspEnv(env_cfg, num_envs), env_cfg, None
    if env_kind == "grasp":
        try:
            from tog_sim.env import BatchedGraspEnv, EnvConfig
        except ImportError as exc:
            raise RuntimeError("env_kind 'grasp' needs tog_sim.env, which is not importable: "
                               f"{exc}. Use env_kind: toy for the test env.") from exc
        overrides = dict(env_overrides)
        targets = overrides.get("targets_path")
        if targets and not targets.startswith(PACKAGE_SCHEME) and not Path(targets).is_absolute() \
                and not Path(targets).exists():
            overrides["targets_path"] = str(REPO / targets)  # committed configs name it from the repo root
        env_cfg = load_config(EnvConfig, overrides)
        decoder = load_decoder(env_cfg, synergy_path)
        return BatchedGraspEnv(env_cfg, num_envs, decoder=decoder, num_threads=num_threads), env_cfg, decoder
    raise ValueError(f"unknown env_kind {env_kind!r}; valid: 'grasp', 'toy'")


def load_decoder(env_cfg: Any, synergy_path: str | None):
    """The synergy decoder for a latent hand action space (pca / vae), or None.

    None for ``joint`` actions, and for pca / vae when no artifact exists yet: the env then
    uses its named stand-in (``tog_sim.decoders.LinearStandInDecoder``) and says so here.
    """
    mode = getattr(env_cfg, "hand_action_mode", "joint")
    if mode == "joint":
        return None
    latent_dim = int(getattr(env_cfg, "stand_in_latent_dim", 2))
    if synergy_path is None:
        try:
            from tog_synergy.artifacts import default_path
        except ImportError:
            default_path = None
        path = default_path(mode, latent_dim) if default_path is not None else None
        if path is None or not Path(path).is_file():
            warnings.warn(f"no {mode} synergy artifact ({path}); the env uses its LinearStandInDecoder "
                          f"(not a learned synergy) with latent dim {latent_dim}", stacklevel=2)
            return None
        synergy_path = str(path)
    from tog_synergy.models import load_synergy

    decoder = load_synergy(synergy_path)
    if int(decoder.latent_dim) != latent_dim:
        raise ValueError(f"synergy {synergy_path} has latent dim {decoder.latent_dim}, but the env config says "
                         f"stand_in_latent_dim {latent_dim}; set env.stand_in_latent_dim to match")
    return decoder


def env_fingerprint(env, env_cfg: Any, decoder=None) -> dict[str, Any]:
    """Flat dict of what a trained policy depends on outside its weights.

    The grasp env: ``tog_policy.fingerprint.grasp_fingerprint`` (MJCF sha256, dt, substeps,
    control rate, episode length, OSC gains, action scales, targets, synergy sha256, layouts).
    Other envs: ``env.fingerprint()`` if provided, else every env config field flattened.
    """
    if type(env).__name__ == "BatchedGraspEnv":
        from tog_policy.fingerprint import grasp_fingerprint

        return grasp_fingerprint(env_cfg, getattr(env, "decoder", decoder), env.observation_layout,
                                 env.action_layout)
    if hasattr(env, "fingerprint"):
        fp = dict(env.fingerprint())
    else:
        fp = _flatten(to_dict(env_cfg), "env")
        fp["env_config_sha256"] = config_hash(env_cfg)
    fp["obs_dim"] = int(env.obs_dim)
    fp["action_dim"] = int(env.action_dim)
    fp["observation_layout"] = [[n, s.start, s.stop] for n, s in env.observation_layout]
    fp["action_layout"] = [[n, s.start, s.stop] for n, s in env.action_layout]
    fp["synergy_sha256"] = getattr(decoder, "sha256", None) if decoder is not None else None
    return fp


def _flatten(d: dict, prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def object_names(env) -> tuple[str, ...]:
    """Object names in the order of ``info['object_index']``."""
    if hasattr(env, "object_names"):
        return tuple(env.object_names)
    from tog_sim.objects import OBJECT_NAMES

    return tuple(OBJECT_NAMES)


def intent_names(env) -> tuple[str, ...]:
    """Intent names in the order of ``info['intent_index']``."""
    return tuple(getattr(env, "intent_names", INTENTS))


def human_postures(env_kind: str, objects: tuple[str, ...], intents: tuple[str, ...]) -> dict | None:
    """{(object_index, intent_index): (K, 16) retargeted human finger postures (rad)}, or None if absent."""
    if env_kind == "toy":
        from training.toy_env import toy_human_postures

        return {(o, i): toy_human_postures(o, i) for o in range(len(objects)) for i in range(len(intents))}
    try:
        from tog_synergy.artifacts import default_postures_path
        from tog_synergy.postures import load_retargeted_postures
    except ImportError:
        return None
    path = default_postures_path()
    if not Path(path).is_file():
        return None
    table = load_retargeted_postures(path)
    out = {}
    for o, obj in enumerate(objects):
        for i, intent in enumerate(intents):
            postures = np.asarray(table.get((obj, intent), np.zeros((0, 16))), dtype=np.float64)
            if postures.size:
                out[(o, i)] = postures
    return out


def nominal_start(env_kind: str, env_overrides: dict) -> dict:
    """The env overrides with the start-state curriculum off: validation and evaluation always
    start every episode from the nominal start. Unchanged for an env config without a
    ``start_curriculum`` field (the toy env)."""
    if env_kind != "grasp":
        return dict(env_overrides)
    from dataclasses import fields

    from tog_sim.env_config import EnvConfig

    if "start_curriculum" not in {f.name for f in fields(EnvConfig)}:
        return dict(env_overrides)
    return {**env_overrides, "start_curriculum": {"pregrasp_fraction": 0.0}}
