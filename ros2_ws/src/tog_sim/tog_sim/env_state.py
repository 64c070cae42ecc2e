"""Exact resume of a ``BatchedGraspEnv``: its whole state as numpy arrays (no pickle).

Everything a later step reads: per env the MuJoCo integration state (mj_getState: time, qpos,
qvel, act, warm start, ctrl, applied forces, ...), MuJoCo's sleep arrays (island sleeping is not
in mj_getState) and warning counters, the RNG streams, the episode bookkeeping, the state buffers
and the perception model's draws. Per-env model parameters are re-derived from the stored physics
factors (the randomizer's draw re-applied, then mj_setConst), which reproduces them bit for bit.
The trainer saves the arrays with safetensors.

A friend module of ``tog_sim.env``: it reads and writes the env's private buffers by name.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import mujoco
import numpy as np

from .config import to_dict
from .randomization import PERCEPTION, PhysicsDraw

STATE_SIGNATURE = mujoco.mjtState.mjSTATE_INTEGRATION
SLEEP_ARRAYS = ("tree_asleep", "tree_awake", "body_awake", "body_awake_ind", "parent_awake_ind", "dof_awake_ind")
SLEEP_COUNTS = ("ntree_awake", "nbody_awake", "nparent_awake", "nv_awake")
STATE_FIELDS = ("object_index", "intent_index", "episode_step", "episode_id", "pregrasp_start",
                "physics_factors", "_lift_streak", "_episode_seed", "_qpos", "_qvel", "_sens",
                "_physics_warning", "_hand_contacts", "_table_contacts", "_ctrl")
"""The env attributes saved as they are (``env.<name>`` keys)."""

HASH_OMITTED_AT_DEFAULT: dict[str, object] = {"cell_scale": {}, "aim": "target", "cell_weights": {}}
"""start_curriculum fields added after runs were saved: at their default they are left out of the
resume hash, so the env state of a run saved before them still loads (a set value still counts).
The randomization's perception fields are left out the same way while they are 0."""


def generator_to_array(rng: np.random.Generator) -> np.ndarray:
    """(6,) uint64 of a PCG64 generator's state (128-bit state and increment split in halves)."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise TypeError(f"env RNG streams are PCG64, got {st['bit_generator']}")
    s, inc, low = st["state"]["state"], st["state"]["inc"], (1 << 64) - 1
    return np.array([s >> 64, s & low, inc >> 64, inc & low, st["has_uint32"], st["uinteger"]], dtype=np.uint64)


def generator_from_array(a: np.ndarray) -> np.random.Generator:
    """The generator of :func:`generator_to_array`."""
    a = [int(x) for x in a]
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = {"bit_generator": "PCG64", "state": {"state": (a[0] << 64) | a[1],
                               "inc": (a[2] << 64) | a[3]}, "has_uint32": a[4], "uinteger": a[5]}
    return rng


def resume_config_sha256(config) -> np.ndarray:
    """sha256 of an EnvConfig's randomization and curriculum (not in the checkpoint fingerprint)."""
    curriculum = to_dict(config.start_curriculum)
    for key, default in HASH_OMITTED_AT_DEFAULT.items():
        if curriculum.get(key) == default:
            del curriculum[key]
    randomization = to_dict(config.randomization)
    for key in PERCEPTION:
        if not getattr(config.randomization, key):
            del randomization[key]
    text = json.dumps([randomization, curriculum], sort_keys=True)
    return np.frombuffer(hashlib.sha256(text.encode()).digest(), dtype=np.uint8).copy()


def state_dict(env: Any) -> dict[str, np.ndarray]:
    """The full state of ``env``, a ``tog_sim.env.BatchedGraspEnv`` (see the module docstring)."""
    if not env._has_reset:
        raise RuntimeError("call reset(seeds) before state_dict()")
    m = env.model
    mj_state = np.zeros((env.num_envs, mujoco.mj_stateSize(m, STATE_SIGNATURE)))
    for i, d in enumerate(env.datas):
        mujoco.mj_getState(env.models[i], d, mj_state[i], STATE_SIGNATURE)
    state = {f"env.{k}": np.array(getattr(env, k)) for k in STATE_FIELDS}
    state.update({
        "mj.state": mj_state,
        "mj.warning_number": np.stack([d.warning.number.copy() for d in env.datas]),
        "mj.sleep_counts": np.array([[getattr(d, k) for k in SLEEP_COUNTS] for d in env.datas], dtype=np.int64),
        "rng.pcg64": np.stack([generator_to_array(r) for r in env._rngs]),
        "env.fixed_object": np.array([-1 if k is None else k for k in env._fixed_object], dtype=np.int64),
        "env.fixed_intent": np.array([-1 if k is None else k for k in env._fixed_intent], dtype=np.int64),
        "env.training_env_steps": np.array([env._training_env_steps], dtype=np.int64),
        "env.resume_config_sha256": resume_config_sha256(env.config),
    })
    state.update({f"mj.{k}": np.stack([getattr(d, k).copy() for d in env.datas]) for k in SLEEP_ARRAYS})
    if env._perception is not None:
        state.update({f"perception.{k}": v for k, v in env._perception.state_dict().items()})
    return state


def load_state_dict(env: Any, state: dict[str, np.ndarray]) -> None:
    """Restore :func:`state_dict` into ``env``, a ``BatchedGraspEnv`` (the same size, model, randomization and curriculum
    configs); its next step then continues bit-identically. ValueError says what does not fit."""
    m = env.model
    expected = {"mj.state": (env.num_envs, mujoco.mj_stateSize(m, STATE_SIGNATURE)), "env._qpos": (env.num_envs, m.nq),
                "env._sens": (env.num_envs, m.nsensordata), "env.episode_id": (env.num_envs,)}
    for key, shape in expected.items():
        if key not in state:
            raise ValueError(f"env state lacks {key!r}: not a BatchedGraspEnv.state_dict()")
        if tuple(np.shape(state[key])) != shape:
            raise ValueError(f"env state {key!r} has shape {np.shape(state[key])}, this env needs {shape} "
                             f"(num_envs {env.num_envs}, the same scene): resume with the run's own config")
    if not np.array_equal(state["env.resume_config_sha256"], resume_config_sha256(env.config)):
        raise ValueError("env state was saved under other randomization / start_curriculum settings: resume "
                         "with the checkpoint's configs/env.yaml, or start a new run")
    for k in STATE_FIELDS:
        getattr(env, k)[...] = state[f"env.{k}"]
    env._rngs = [generator_from_array(a) for a in state["rng.pcg64"]]
    env._fixed_object = [None if k < 0 else int(k) for k in state["env.fixed_object"]]
    env._fixed_intent = [None if k < 0 else int(k) for k in state["env.fixed_intent"]]
    env._training_env_steps = int(state["env.training_env_steps"][0])
    if env._perception is not None:
        env._perception.load_state_dict({k.split(".", 1)[1]: v for k, v in state.items()
                                         if k.startswith("perception.")})
    for i, d in enumerate(env.datas):
        mi = env.models[i]
        if env._randomizer is not None:
            env._randomizer.apply(mi, PhysicsDraw(*(float(x) for x in env.physics_factors[i])))
            mujoco.mj_setConst(mi, d)
        mujoco.mj_setState(mi, d, np.asarray(state["mj.state"][i], dtype=np.float64), STATE_SIGNATURE)
        # Derived quantities of every body (sleeping ones are not recomputed by mj_step1), then
        # the sleep arrays, then exactly what the env's last mj_step1 left behind.
        mujoco.mj_forward(mi, d)
        mujoco.mj_setState(mi, d, np.asarray(state["mj.state"][i], dtype=np.float64), STATE_SIGNATURE)
        for k in SLEEP_ARRAYS:
            getattr(d, k)[:] = state[f"mj.{k}"][i]
        for k, v in zip(SLEEP_COUNTS, state["mj.sleep_counts"][i]):
            setattr(d, k, int(v))
        mujoco.mj_step1(mi, d)
        d.warning.number[:] = state["mj.warning_number"][i]
        d.sensordata[:] = env._sens[i]
        if env.own_osc:
            env._osc.gather(d, i, env._osc_buf)
    env._has_reset = True
    env._advanced = False
    env._last_measurements = env._measure()
