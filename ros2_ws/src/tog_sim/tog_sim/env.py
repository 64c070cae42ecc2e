"""The batched grasp env: N MuJoCo envs stepped on worker threads, the paper's reward.

    env = BatchedGraspEnv(EnvConfig(), num_envs=256)
    obs = env.reset(np.arange(256))                      # (N, obs_dim) float32
    obs, reward, reward_terms, done, info = env.step(actions)   # actions (N, action_dim) in [-1, 1]

Per env: one target object (of the three on the table) and one intent (use / handoff). The
target object goes to the centre slot with Gaussian position and yaw noise; the other two
objects rest in the side slots.

Control (``control_hz``, default 25 Hz): each step, the arm action is a displacement of the
palm frame (PALM_SITE) relative to its current pose: position ``a[0:3] *
action_position_scale_m`` (m) and axis-angle ``a[3:6] * action_rotation_scale_rad`` (rad),
both in the base frame, with no memory between steps. The OSC turns it into arm torques once
per control step, held over the physics substeps. The hand action (``action_layout``):
``joint`` mode maps a[6:22] linearly onto the 16 finger joint ranges; ``pca`` / ``vae`` map
a[6:6+k] onto the decoder's latent box and decode to finger joint targets. The three wrist
joints are held at 0 rad by position servos.

Episodes end at ``episode_s`` (time_limit) or when the physics diverges (non-finite state or
a MuJoCo instability warning, penetration beyond ``divergence_penetration_m``, joint speed
beyond ``divergence_qvel``);
done envs are reset inside ``step`` and the returned obs is the first of the new episode,
while ``info`` describes the finished one. Success: the target object raised at least
``lift_threshold_m`` above its resting height while touching the hand, over the whole last
``success_hold_s`` of the episode.

Determinism: env i's randomness comes only from ``np.random.default_rng(seeds[i])`` given to
``reset``; each new episode draws its seed from that stream, so env i of a batch behaves
exactly like a single env reset with the same seed.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import fields
from typing import NamedTuple

import mujoco
import numpy as np

from . import constants as C
from . import env_state, privileged
from .action_map import ActionMap
from .arrays import nan_to_num
from .decoders import OPEN_HAND_RAD, LinearStandInDecoder
from .env_config import EnvConfig
from .objects import OBJECT_NAMES, get_object
from .observation import observation_layout
from .osc import OperationalSpaceController, OSCBuffers
from .placement import OBJECT_NOMINAL_YAW_RAD, ObjectPlacer
from .randomization import ModelRandomizer, PerceptionModel, draw_physics
from .rewards import is_grasping
from .robot import (
    HAND_PARTS,
    Measurements,
    RobotIndices,
    distances_to_targets,
    hand_contacts,
    intent_correct,
    load_targets,
    measure,
    observation_from_measurements,
    observation_switches,
    table_contacts,
)
from .scene import build_model
from .task import GraspTask
from .workers import ChunkPool

__all__ = ["BatchedGraspEnv", "EnvConfig", "GraspEnv", "StepResult", "load_targets", "OBJECT_NOMINAL_YAW_RAD"]

_INSTABILITY_WARNINGS = np.array(
    [int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL), int(mujoco.mjtWarning.mjWARN_BADQACC)]
)



class StepResult(NamedTuple):
    """One control step of N envs (unpacks as ``obs, reward, reward_terms, done, info``)."""

    obs: np.ndarray | None
    """(N, obs_dim) float32: the next observation (the first of a new episode where one ended);
    None from ``step_commands(..., observe=False)``."""
    reward: np.ndarray
    """(N,) the step's reward (zeros from ``step_commands(..., score=False)``)."""
    reward_terms: dict[str, np.ndarray]
    """Weighted reward terms (name -> (N,)), summing to the reward (empty with ``score=False``)."""
    done: np.ndarray
    """(N,) bool: the episode ended at this step."""
    info: dict[str, np.ndarray]
    """Per-env arrays describing the step (of the finished episode where one ended)."""


class BatchedGraspEnv:
    """N grasp envs on ``num_threads`` worker threads (see the module docstring).

    Layers: ``tog_sim.robot`` (indices, measurements, observation), ``tog_sim.action_map``
    (actions -> commands), ``tog_sim.task`` (reward, success, divergence), ``tog_sim.osc``
    (torques); the env owns the physics, the resets (randomization, curriculum) and the threads.
    """

    def __init__(self, config: EnvConfig, num_envs: int, decoder=None, num_threads: int = 2,
                 auto_reset: bool = True, own_osc: bool = True):
        if num_envs < 1 or num_threads < 1:
            raise ValueError(f"num_envs and num_threads must be >= 1, got {num_envs} and {num_threads}")
        self.config = config
        self.num_envs = n = num_envs
        self.auto_reset = auto_reset
        """Reset done envs inside step (training); False leaves them at their final state (the graph)."""
        self.own_osc = own_osc
        """The env turns actions into arm torques with its own OSC (``step``); False: the torques come
        from outside (``step_commands`` only: the graph's sim, whose OSC is a node), and the env's OSC
        gathers nothing after each step."""
        self.model = m = build_model(config.physics)
        """The nominal model (shared by every env unless physics is randomized)."""
        if config.randomization.physics_randomized:
            self._randomizer: ModelRandomizer | None = ModelRandomizer(m)
            self.models = [copy.deepcopy(m) for _ in range(n)]
        else:
            self._randomizer = None
            self.models = [m] * n
        """Env i's model: its own copy when physics is randomized (per-env masses, frictions, gains)."""
        self.datas = [mujoco.MjData(m) for _ in range(n)]
        self.indices = RobotIndices.from_model(m, config.physics.objects_at_rest)
        self.targets = load_targets(config.targets_path)
        """Grasp targets (objects, intents, 3) in object frames (m)."""
        if config.hand_action_mode != "joint" and decoder is None:
            decoder = LinearStandInDecoder(config.stand_in_latent_dim)
        self.decoder = decoder if config.hand_action_mode != "joint" else None
        self.action_map = ActionMap.from_config(config, self.decoder)
        self.action_layout = self.action_map.layout
        self.action_dim = self.action_map.action_dim
        self.observation_layout = observation_layout(**observation_switches(config))
        self.obs_dim = self.observation_layout[-1][1].stop
        self.task = GraspTask(config)
        self.privileged_layout = privileged.privileged_layout(config.observe_intent_target)
        """Privileged state for a critic (``tog_sim.privileged``): with the grasp point where the actor lacks it."""
        self.privileged_dim = self.privileged_layout[-1][1].stop
        self._perception = PerceptionModel(config.randomization, n, config.episode_steps) if config.randomization.perception_enabled else None
        """The camera-grade object pose estimate the observation reads (None: the true pose)."""
        self._placer = ObjectPlacer(config, self.indices, self.targets)
        """Places the objects and, for the curriculum, the arm at each reset (``tog_sim.placement``)."""

        self._osc = OperationalSpaceController(m, config.osc)
        self._osc_buf = OSCBuffers(n)
        self._substeps = config.substeps

        self._qpos = np.zeros((n, m.nq))
        self._qvel = np.zeros((n, m.nv))
        self._sens = np.zeros((n, m.nsensordata))
        self._physics_warning = np.zeros(n, dtype=bool)
        self._hand_contacts = np.zeros((n, len(HAND_PARTS), len(OBJECT_NAMES)), dtype=bool)
        """(env, hand part, object): that hand part touches that object now."""
        self._table_contacts = np.zeros((n, 1 + len(OBJECT_NAMES)), dtype=bool)
        """(env, [hand, object k]): the hand / object k touches the table now."""
        self._ctrl = np.zeros((n, m.nu))
        self._training_env_steps = 0
        self._last_measurements: Measurements | None = None
        """Measurements behind the last observation (reused by privileged_observation)."""
        self.object_index = np.zeros(n, dtype=int)
        self.intent_index = np.zeros(n, dtype=int)
        self.episode_step = np.zeros(n, dtype=int)
        self.episode_id = np.zeros(n, dtype=int)
        self.pregrasp_start = np.zeros(n, dtype=bool)
        """Env i's episode started at the curriculum's pre-grasp pose."""
        self.physics_factors = np.ones((n, 5))
        """Env i's drawn physics factors this episode (``randomization.PhysicsDraw`` field order)."""
        self._lift_streak = np.zeros(n, dtype=int)
        self._fixed_object: list[int | None] = [None] * n
        self._fixed_intent: list[int | None] = [None] * n
        self._rngs = [np.random.default_rng(0) for _ in range(n)]
        self._episode_seed = np.zeros(n, dtype=np.int64)

        self._workers = ChunkPool(n, num_threads, self._osc.copy_for_thread)
        self._has_reset = False
        self._advanced = False  # advance_commands ran and conclude_step has not yet
        self.keep_final_observation = False
        """Keep each finished episode's last observation for :meth:`final_observation` (the Gymnasium
        adapter sets it; off, step does no extra work)."""
        self._final_obs = np.zeros((n, self.obs_dim), dtype=np.float32)

    # ------------------------------------------------------------------ public API

    def reset(
        self, seeds: np.ndarray, objects: list[str] | None = None, intents: list[str] | None = None
    ) -> np.ndarray:
        """Reset every env; env i is seeded by seeds[i]. Returns obs (N, obs_dim) float32.

        ``objects`` / ``intents`` (length N) pin env i's target object / intent for all its
        episodes; None draws them at random each episode. Unknown names raise ValueError
        listing the valid ones.
        """
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.shape[0] != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {seeds.shape[0]}")
        self._fixed_object, self._fixed_intent = _pinned_cells(objects, intents, self.num_envs)
        for i in range(self.num_envs):
            self._rngs[i] = np.random.default_rng(int(seeds[i]))
            self.episode_id[i] = -1
            self._reset_env(i)
        self._has_reset = True
        self._advanced = False
        return self._observe()

    def step(self, actions: np.ndarray, score: bool = True) -> StepResult:
        """Advance every env by one control step under policy actions (N, action_dim); see the
        module docstring. Returns a StepResult (obs, reward, reward_terms, done, info);
        ``score=False`` skips the reward (see ``step_commands``)."""
        if not self._has_reset:
            raise RuntimeError("call reset(seeds) before step()")
        if not self.own_osc:
            raise RuntimeError("this env was built with own_osc=False (its arm torques come from outside): "
                               "call step_commands(arm_torques, finger_targets)")
        if np.shape(actions) != (self.num_envs, self.action_dim):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.action_dim}), got {np.shape(actions)}")
        clean = self.action_map.sanitize(actions)
        a = clean.actions
        std = self.config.randomization.action_noise_std
        if std > 0:  # training-only action noise, after the one clip, clipped back into the box
            a = np.clip(a + np.stack([r.normal(0.0, std, self.action_dim) for r in self._rngs]), -1.0, 1.0)
        cmd = self.action_map.commands(a)
        # The displacement and latent go through the graph's wire format (twist, float32), so the
        # ROS graph, which carries them as messages, applies bit-identical commands.
        torques = self._osc.torques(self._osc_buf, self.action_map.wire_displacement(cmd.displacement))
        return self.step_commands(torques, self.action_map.finger_targets(cmd.hand), clean.invalid, clean.clipped,
                                  score=score)

    def step_commands(self, arm_torques: np.ndarray, finger_targets: np.ndarray,
                      invalid: np.ndarray | None = None, clipped: np.ndarray | None = None,
                      observe: bool = True, score: bool = True) -> StepResult:
        """Advance every env by one control step under explicit commands: arm torques (N, 7) N m
        (held over the substeps) and finger joint targets (N, 16) rad. Returns as ``step``.

        This is the whole of ``step`` after the action mapping; the ROS sim node calls it with
        the commands it received, and ``observe=False``: its policy builds the observation from
        the messages, so the result's ``obs`` is None and the step skips building it; and
        ``score=False``: nothing in the graph reads the reward, so the step skips computing it
        (reward zeros, no terms; success, lift, divergence and the info are computed as ever).
        """
        self.advance_commands(arm_torques, finger_targets)
        return self.conclude_step(invalid, clipped, observe=observe, score=score)

    def advance_commands(self, arm_torques: np.ndarray, finger_targets: np.ndarray) -> None:
        """The physics half of ``step_commands``: apply the commands and run the substeps. The
        state buffers (and each env's MjData) then hold the new state; its verdicts, reward and
        info come from ``conclude_step``, which must follow before the next advance. The graph's
        sim publishes the new joint states in between, so its policy works on them while the
        sim computes the verdicts."""
        if not self._has_reset:
            raise RuntimeError("call reset(seeds) before step_commands()")
        if self._advanced:
            raise RuntimeError("advance_commands() twice without conclude_step(): conclude the step first")
        ix = self.indices
        self._ctrl[:, ix.arm_act] = arm_torques
        self._ctrl[:, ix.wrist_act] = 0.0
        self._ctrl[:, ix.finger_act] = finger_targets
        self._workers.run(self._advance_chunk)
        self.episode_step += 1
        self._training_env_steps += self.num_envs
        self._advanced = True

    def conclude_step(self, invalid: np.ndarray | None = None, clipped: np.ndarray | None = None,
                      observe: bool = True, score: bool = True) -> StepResult:
        """The verdicts half of ``step_commands`` (after ``advance_commands``): measurements,
        success, divergence, reward, info, resets and the observation. Returns as ``step``."""
        if not self._advanced:
            raise RuntimeError("conclude_step() without advance_commands(): advance first")
        self._advanced = False
        ix = self.indices
        zeros = np.zeros(self.num_envs, dtype=int)
        invalid = zeros if invalid is None else invalid
        clipped = zeros if clipped is None else clipped
        meas = self._measure()
        touching = self._sens[np.arange(self.num_envs), ix.touch[self.object_index]] > 0
        penetration = np.maximum(0.0, -self._sens[:, ix.deepest_contact])
        grasping = self._grasping()
        diverged = self.task.diverged(self._physics_warning, self._qpos, self._qvel, penetration)
        rows = np.arange(self.num_envs)
        hand_on_table = self._table_contacts[:, 0].copy()
        object_on_table = self._table_contacts[rows, 1 + self.object_index]
        grasp_obj = meas.grasp_point_in_object()
        dist_to_targets = distances_to_targets(grasp_obj, self.targets, self.object_index)
        out = self.task.step(meas, touching, grasping, diverged, self._lift_streak, self.episode_step,
                             ~(hand_on_table | object_on_table), intent_correct(dist_to_targets, self.intent_index),
                             score=score)
        self._lift_streak = out.lift_streak
        info = _step_info(out, diverged, self, grasp_obj, dist_to_targets, meas, touching, grasping,
                          hand_on_table, object_on_table, penetration, self._qpos[:, ix.finger_q], invalid, clipped)
        if self.keep_final_observation and out.done.any():
            self._final_obs[out.done] = observation_from_measurements(
                meas, self.object_index, self.intent_index, **observation_switches(self.config))[out.done]
        reset = np.flatnonzero(out.done) if self.auto_reset else ()
        for i in reset:
            self._reset_env(int(i))
        # meas is the state now unless an env was reset since: measure again only then
        self._last_measurements = self._measure() if len(reset) else meas
        obs = self._observation(self._last_measurements) if observe else None
        return StepResult(obs, out.reward, out.terms, out.done, info)

    def set_config(self, config: EnvConfig) -> None:
        """Swap in ``config`` mid-run (a training stage): it may differ from the current config only
        in ``EnvConfig.runtime_fields`` (reward weights and gates, the start-state curriculum).
        Applies from the next step (reward) and the next reset (curriculum); episodes in progress
        carry on. Raises ValueError naming any other field that differs."""
        if not isinstance(config, EnvConfig):
            raise TypeError(f"set_config needs an EnvConfig, got {type(config).__name__}")
        fixed = [f.name for f in fields(EnvConfig)
                 if f.name not in EnvConfig.runtime_fields and getattr(config, f.name) != getattr(self.config, f.name)]
        if fixed:
            raise ValueError(f"set_config can change only {', '.join(EnvConfig.runtime_fields)} of a running env; "
                             f"{', '.join(fixed)} differ: build a new env for those")
        self.config = config
        self._placer.config = config
        self.task = GraspTask(config)  # the task keeps its config (reward scales and gates)

    def set_training_progress(self, env_steps: int) -> None:
        """Tell the env how many training env steps have run (the trainer calls this before each
        rollout, and after a resume): the start-state curriculum's share decays with it."""
        self._training_env_steps = int(env_steps)

    @property
    def pregrasp_fraction(self) -> float:
        """The start-state curriculum's share of pre-grasp starts now (before any per-object factor)."""
        return self.config.start_curriculum.fraction_at(self._training_env_steps)

    def privileged_observation(self) -> np.ndarray:
        """(N, privileged_dim) float32 of the current state (aligned with the last observation)."""
        rows = np.arange(self.num_envs)
        v_adr = self.indices.object_v[self.object_index]
        twist = self._qvel[rows[:, None], v_adr[:, None] + np.arange(6)]
        return privileged.privileged_state(self._last_measurements, twist, self._hand_contacts[rows, :, self.object_index],
                                           self._grasping(), self.physics_factors,
                                           with_target=not self.config.observe_intent_target)

    def final_observation(self) -> np.ndarray:
        """(N, obs_dim) float32: row i is env i's observation at the last step of its most recently
        finished episode, before the auto-reset (needs ``keep_final_observation``; rows of envs that
        have not finished an episode since are stale). Without the training observation noise:
        drawing it here would shift the env's random streams."""
        if not self.keep_final_observation:
            raise RuntimeError("set env.keep_final_observation = True before stepping to get final observations")
        return self._final_obs.copy()

    def measurements(self) -> Measurements:
        """Named task quantities of every env now (``tog_sim.robot.Measurements``)."""
        return self._measure()

    def intent_target_in_object(self, object_index: np.ndarray | None = None,
                                intent_index: np.ndarray | None = None) -> np.ndarray:
        """The commanded intent's grasp target (N, 3) in each env's object frame (m), or for the
        given object and intent indices: privileged, for the scripted demonstrator when the
        policy does not observe the target."""
        objects = self.object_index if object_index is None else np.asarray(object_index)
        intents = self.intent_index if intent_index is None else np.asarray(intent_index)
        return self.targets[objects, intents]

    def hand_targets(self, hand_actions: np.ndarray) -> np.ndarray:
        """Finger joint targets (N, 16) in rad for hand actions in [-1, 1] (per the hand mode)."""
        return self.action_map.hand_targets(hand_actions)

    def current_finger_targets(self, i: int) -> np.ndarray:
        """The finger joint targets (16,) rad env i's servos hold now."""
        return self._ctrl[i, self.indices.finger_act].copy()

    def close(self) -> None:
        """Stop the worker threads."""
        self._workers.close()

    # ------------------------------------------------------------------ exact resume

    def state_dict(self) -> dict[str, np.ndarray]:
        """The full env state as numpy arrays (no pickle), for exact resume with :meth:`load_state_dict`
        (``tog_sim.env_state``)."""
        return env_state.state_dict(self)

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` (this env must have the same size, model and randomization and
        curriculum configs); the next ``step`` then continues bit-identically."""
        env_state.load_state_dict(self, state)

    # ------------------------------------------------------------------ internals


    def _advance_chunk(self, rows: np.ndarray, ctl: OperationalSpaceController) -> None:
        """Physics for some envs: mj_step2 + (substeps-1) mj_step + mj_step1 (= substeps mj_step,
        leaving positions and velocities forwarded for the observation and the next OSC)."""
        sub = self._substeps
        for i in rows:
            m, d = self.models[i], self.datas[i]
            d.ctrl[:] = self._ctrl[i]
            mujoco.mj_step2(m, d)
            if sub > 1:
                mujoco.mj_step(m, d, nstep=sub - 1)
            mujoco.mj_step1(m, d)
            self._read_state(int(i), d, ctl)

    def _read_state(self, i: int, d: mujoco.MjData, ctl: OperationalSpaceController) -> None:
        self._qpos[i] = d.qpos
        self._qvel[i] = d.qvel
        self._sens[i] = d.sensordata
        # MuJoCo resets a data whose state blew up and counts a warning (zeroed by mj_resetData).
        self._physics_warning[i] = d.warning.number[_INSTABILITY_WARNINGS].any()
        hand_contacts(self.indices, d, self._hand_contacts[i])
        table_contacts(self.indices, d, self._table_contacts[i])
        if self.own_osc:
            ctl.gather(d, i, self._osc_buf)

    def _grasping(self) -> np.ndarray:
        """(N,) bool: thumb and at least one other finger touch each env's target object."""
        rows = np.arange(self.num_envs)
        return is_grasping(self._hand_contacts[rows, : len(C.FINGERS), self.object_index])

    def _draw_cell(self, i: int, rng: np.random.Generator) -> tuple[int, int]:
        """Env i's (object, intent) indices for its next episode: pinned ones as pinned, the others
        uniform, or by ``start_curriculum.cell_weights`` (among the cells the pins leave)."""
        fixed_object, fixed_intent = self._fixed_object[i], self._fixed_intent[i]
        weights = self.config.start_curriculum.cell_weight_table()
        if weights is not None and (fixed_object is None or fixed_intent is None):
            allowed = np.ones_like(weights, dtype=bool)
            if fixed_object is not None:
                allowed[np.arange(len(OBJECT_NAMES)) != fixed_object] = False
            if fixed_intent is not None:
                allowed[:, np.arange(len(C.INTENTS)) != fixed_intent] = False
            w = np.where(allowed, weights, 0.0)
            if w.sum() > 0:  # else every cell left weighs 0: draw among them uniformly
                return divmod(int(rng.choice(w.size, p=(w / w.sum()).ravel())), len(C.INTENTS))
        obj = fixed_object if fixed_object is not None else int(rng.integers(len(OBJECT_NAMES)))
        intent = fixed_intent if fixed_intent is not None else int(rng.integers(len(C.INTENTS)))
        return obj, intent

    def _reset_env(self, i: int) -> None:
        """Start a new episode in env i with a seed drawn from its own stream."""
        cfg, ix = self.config, self.indices
        self._episode_seed[i] = self._rngs[i].integers(0, 2**62)
        rng = np.random.default_rng(int(self._episode_seed[i]))
        obj, intent = self._draw_cell(i, rng)
        m, d = self.models[i], self.datas[i]
        rand = cfg.randomization
        # Randomization draws from its own stream of the episode seed, always the same number of
        # draws in the same order, so profile off leaves every other draw as it was.
        rand_rng = np.random.default_rng([int(self._episode_seed[i]), 2]) if rand.enabled else None
        if self._randomizer is not None:
            draw = draw_physics(rand, rand_rng)
            self._randomizer.apply(m, draw)
            mujoco.mj_setConst(m, d)  # derived constants (invweight0, subtree masses) of the new masses
            self.physics_factors[i] = draw.as_array()
        mujoco.mj_resetData(m, d)
        d.qpos[ix.arm_q] = C.ARM_HOME_QPOS_RAD
        if rand_rng is not None:
            d.qpos[ix.arm_q] += rand_rng.uniform(0.0, 1.0, len(ix.arm_q)) * rand.arm_start_noise_rad
        d.qpos[ix.wrist_q] = 0.0
        d.qpos[ix.finger_q] = OPEN_HAND_RAD
        spawn = np.zeros(3)  # the target object's uniform x, y (m) and yaw (rad) offsets
        if rand_rng is not None:
            spawn = rand_rng.uniform(-1.0, 1.0, 3) * [rand.spawn_xy_range_m, rand.spawn_xy_range_m,
                                                       rand.spawn_yaw_range_rad]
        self._placer.place_objects(d, obj, rng, spawn, rand.spawn_xy_range_m > 0 or rand.spawn_yaw_range_rad > 0)
        if self._perception is not None:  # its own stream of the episode seed
            self._perception.reset_env(i, np.random.default_rng([int(self._episode_seed[i]), 3]))
        self.pregrasp_start[i] = False
        fraction = self.config.start_curriculum.fraction_at(self._training_env_steps, OBJECT_NAMES[obj],
                                                               C.INTENTS[intent])
        if fraction > 0.0:
            # A separate stream of the episode seed: curriculum-off episodes draw exactly as before.
            start_rng = np.random.default_rng([int(self._episode_seed[i]), 1])
            if start_rng.random() < fraction:
                self.pregrasp_start[i] = self._placer.place_at_pregrasp(m, d, obj, intent, start_rng)
        d.ctrl[:] = 0.0
        d.ctrl[ix.finger_act] = OPEN_HAND_RAD
        self._ctrl[i] = d.ctrl
        mujoco.mj_forward(m, d)
        self.object_index[i] = obj
        self.intent_index[i] = intent
        self.episode_step[i] = 0
        self.episode_id[i] += 1
        self._lift_streak[i] = 0
        self._read_state(i, d, self._osc)

    def _measure(self) -> Measurements:
        return measure(self.indices, self._qpos, self._qvel, self._sens, self.object_index, self.intent_index,
                       self.targets)

    def _observe(self) -> np.ndarray:
        self._last_measurements = self._measure()
        return self._observation(self._last_measurements)

    def _observation(self, meas: Measurements) -> np.ndarray:
        """The observation of measurements ``meas`` of the current state, with the training noise and,
        where the randomization has a perception model, the object pose as a camera would estimate it
        (every object-derived field from the estimate; the reward, the verdicts and the privileged
        state keep the true pose)."""
        cfg = self.config
        if self._perception is not None:
            pos, quat = self._perception.observe(meas.object_pos, meas.object_quat)
            meas = dataclasses.replace(meas, object_pos=pos, object_quat=quat,
                                       lift_height_m=meas.lift_height_m + (pos[:, 2] - meas.object_pos[:, 2]))
        obs = observation_from_measurements(meas, self.object_index, self.intent_index, **observation_switches(cfg))
        std = cfg.randomization.observation_noise_std
        if std > 0:  # training-only observation noise (the graph's observer never adds it)
            obs = obs + np.stack([r.normal(0.0, std, self.obs_dim) for r in self._rngs]).astype(np.float32)
        return obs

    def __del__(self) -> None:
        workers = getattr(self, "_workers", None)
        if workers is not None:
            workers.close(wait=False)


def _pinned_cells(objects: list[str] | None, intents: list[str] | None,
                  n: int) -> tuple[list[int | None], list[int | None]]:
    """Per env, the pinned object and intent indices (None: drawn each episode); ValueError names the
    valid objects / intents or the length expected."""
    for name, values in (("objects", objects), ("intents", intents)):
        if values is not None and len(values) != n:
            raise ValueError(f"{name} must have {n} entries, got {len(values)}")
    fixed_object = [None] * n if objects is None else [OBJECT_NAMES.index(get_object(o).name) for o in objects]
    fixed_intent = [None] * n if intents is None else [C.intent_index(i) for i in intents]
    return fixed_object, fixed_intent


def _step_info(out, diverged, env: BatchedGraspEnv, grasp_obj, dist_to_targets, meas, touching, grasping, hand_on_table,
               object_on_table, penetration, finger_qpos, invalid, clipped) -> dict[str, np.ndarray]:
    """A step's info (``StepResult.info``): the task's verdicts, copies of ``env``'s episode
    bookkeeping and what the grasp looked like, non-finite values made finite."""
    return {
        "success": out.success,
        "lifted": out.lifted,
        "time_limit": out.time_limit,
        "diverged": diverged,
        "episode_id": env.episode_id.copy(),
        "episode_seed": env._episode_seed.copy(),
        "episode_step": env.episode_step.copy(),
        "object_index": env.object_index.copy(),
        "intent_index": env.intent_index.copy(),
        "grasp_point_obj": nan_to_num(grasp_obj),
        "dist_to_targets": nan_to_num(dist_to_targets, nan=np.inf),
        "lift_height_m": nan_to_num(meas.lift_height_m),
        "touching": touching,
        "grasping": grasping,
        "pressing": touching & ~grasping,
        "hand_on_table": hand_on_table,
        "object_on_table": object_on_table,
        "pregrasp_start": env.pregrasp_start.copy(),
        "penetration_m": nan_to_num(penetration, nan=np.inf),
        "finger_qpos": nan_to_num(finger_qpos),
        "invalid_actions": invalid,
        "clipped_actions": clipped,
    }


class GraspEnv:
    """Single-env convenience over BatchedGraspEnv (batch size 1): unbatched arrays and scalars."""

    def __init__(self, config: EnvConfig, decoder=None):
        self.batched = BatchedGraspEnv(config, 1, decoder=decoder, num_threads=1)
        self.observation_layout = self.batched.observation_layout
        self.action_layout = self.batched.action_layout
        self.obs_dim = self.batched.obs_dim
        self.action_dim = self.batched.action_dim

    def reset(self, seed: int, object_name: str | None = None, intent: str | None = None) -> np.ndarray:
        """Reset with ``seed``; optionally pin the object and intent. Returns obs (obs_dim,)."""
        objects = None if object_name is None else [object_name]
        intents = None if intent is None else [intent]
        return self.batched.reset(np.array([seed]), objects, intents)[0]

    def step(self, action: np.ndarray):
        """One control step: obs (obs_dim,), reward float, terms {name: float}, done bool, info."""
        out = self.batched.step(np.asarray(action, dtype=float).reshape(1, -1))
        return (
            out.obs[0],
            float(out.reward[0]),
            {k: float(v[0]) for k, v in out.reward_terms.items()},
            bool(out.done[0]),
            {k: v[0] for k, v in out.info.items()},
        )
