"""TEST ENV ONLY: a point-mass "reach, close, lift" task with BatchedGraspEnv's contract.

Not the grasping simulation (that is ``tog_sim.env.BatchedGraspEnv``). This env exists so the
trainer, the evaluation harness and their tests run in milliseconds and have answers that can
be computed by hand. It keeps the real env's interface: ``reset(seeds, objects, intents)``,
``step(actions)`` with auto-reset, per-term rewards, the same ``info`` keys, an observation and
action layout, and the same object and intent names.

The "hand" is a point that moves by ``action[:3] * action_scale_m`` per step (no memory, as the
probe in ``shared/specs/compute_budget.md`` recommends); ``action[3]`` in [-1, 1] is the hand
closure (0 open .. 1 closed, ``(a + 1) / 2``). Each object is a segment on the table between its
use and handoff points (object frame: long axis +y). Closing (closure >= 0.5) within
``grasp_radius_m`` of the segment attaches the object at that grasp point; it then moves with
the hand until the hand opens, when it drops back to the table. Success: attached and lifted at
least ``lift_threshold_m`` at the episode's last step. Episodes end only at the time limit.

Like the grasp env it reports per-step ``info["grasping"]`` (the object is attached) and
``info["pressing"]`` (the hand within ``grasp_radius_m`` of the object but not holding it), a
privileged state for a critic (``privileged_dim``, ``privileged_observation()``: the commanded
target in the world, the attached flag and the lift height) and takes the trainer's
``set_training_progress(env_steps)`` (recorded in ``training_env_steps``; the toy has no
schedule that uses it).

Reward terms (each weighted by ``reward_scales``):
- ``reach``   1 - tanh(10 d), d = hand to the commanded intent's target (m); in [0, 1]
- ``lift``    clip(lift height / threshold, 0, 1); in [0, 1]
- ``lifted``  1 when lifted at least the threshold; in {0, 1}
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tog_sim.constants import FINGER_JOINTS, INTENTS

TOY_OBJECT_NAMES: tuple[str, ...] = ("hammer", "flashlight", "light_bulb")
"""Same names (and order) as the real scene's objects."""

# Intent targets in the object frame (m): use on the -y end, handoff on the +y end.
TOY_TARGETS_OBJ: np.ndarray = np.array(
    [
        [[0.0, -0.08, 0.0], [0.0, 0.10, 0.0]],  # hammer: handle, head
        [[0.0, -0.05, 0.0], [0.0, 0.07, 0.0]],  # flashlight: body, lens end
        [[0.0, -0.03, 0.0], [0.0, 0.04, 0.0]],  # light bulb: base, glass
    ]
)
"""(object, intent, xyz) target points in the object frame."""

FINGER_LOWER = np.array([j.lower_rad for j in FINGER_JOINTS])
FINGER_UPPER = np.array([j.upper_rad for j in FINGER_JOINTS])


@dataclass(frozen=True)
class ToyEnvConfig:
    """Configuration of the test env :class:`ToyGraspEnv`."""

    episode_steps: int = 40
    """Control steps per episode."""
    action_scale_m: float = 0.02
    """Hand displacement (m) per step for an action of 1."""
    position_noise_m: float = 0.03
    """Std of the object's spawn position noise in x and y (m)."""
    yaw_noise_rad: float = 0.3
    """Std of the object's spawn yaw noise (rad)."""
    hand_home_m: tuple[float, float, float] = (0.0, 0.0, 0.2)
    """Hand start position (m)."""
    object_rest_height_m: float = 0.03
    """Height of a resting object's origin (m)."""
    grasp_radius_m: float = 0.02
    """Distance from the object's segment within which closing the hand attaches it (m)."""
    lift_threshold_m: float = 0.08
    """Lift height that counts as success (m)."""
    include_object_category: bool = True
    """Whether the object one-hot is observed (zeros when false)."""
    reward_scales: dict[str, float] = field(default_factory=lambda: {"reach": 1.0, "lift": 2.0, "lifted": 2.0})
    """Weight of each reward term; keys: reach, lift, lifted."""

    def __post_init__(self) -> None:
        unknown = set(self.reward_scales) - {"reach", "lift", "lifted"}
        if unknown:
            raise ValueError(f"unknown reward term(s) {sorted(unknown)}; valid: reach, lift, lifted")
        if self.episode_steps <= 0:
            raise ValueError("episode_steps must be positive")


def toy_human_postures(object_index: int, intent_index: int) -> np.ndarray:
    """Stand-in "retargeted human postures" (3, 16) for one toy cell: closures base - 0.05, base, base + 0.05."""
    base = 0.6 + 0.1 * object_index + 0.05 * intent_index
    closures = base + np.array([-0.05, 0.0, 0.05])
    return FINGER_LOWER + closures[:, None] * (FINGER_UPPER - FINGER_LOWER)


def _rng_to_array(rng: np.random.Generator) -> np.ndarray:
    st = rng.bit_generator.state
    s, inc = st["state"]["state"], st["state"]["inc"]
    m = (1 << 64) - 1
    return np.array([s >> 64, s & m, inc >> 64, inc & m, st["has_uint32"], st["uinteger"]], dtype=np.uint64)


def _rng_from_array(a: np.ndarray) -> np.random.Generator:
    a = [int(x) for x in a]
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (a[0] << 64) | a[1], "inc": (a[2] << 64) | a[3]},
        "has_uint32": a[4],
        "uinteger": a[5],
    }
    return rng


class ToyGraspEnv:
    """TEST ENV: N point-mass envs with the BatchedGraspEnv interface (vectorized numpy)."""

    object_names = TOY_OBJECT_NAMES
    intent_names = INTENTS
    privileged_layout = [("target_world_m", slice(0, 3)), ("attached", slice(3, 4)), ("lift_height_m", slice(4, 5))]
    """Privileged state for a critic (never the actor)."""
    privileged_dim = 5

    def __init__(self, config: ToyEnvConfig = ToyEnvConfig(), num_envs: int = 16, decoder=None,
                 num_threads: int = 2):
        self.config = config
        self.num_envs = int(num_envs)
        self.decoder = decoder  # unused: the toy hand has one closure dimension
        names = [("hand_pos", 3), ("hand_closure", 1), ("object_pos", 3), ("object_yaw_cos_sin", 2),
                 ("object_rel_hand", 3), ("object_onehot", 3), ("intent_onehot", 2)]
        self.observation_layout = self._layout(names)
        self.action_layout = self._layout([("eef_displacement", 3), ("hand_closure", 1)])
        self.obs_dim = self.observation_layout[-1][1].stop
        self.action_dim = self.action_layout[-1][1].stop
        n = self.num_envs
        self._rngs = [np.random.default_rng(0) for _ in range(n)]
        self.hand = np.zeros((n, 3))
        self.closure = np.zeros(n)
        self.obj_pos = np.zeros((n, 3))
        self.obj_yaw = np.zeros(n)
        self.attached = np.zeros(n, bool)
        self.grasp_offset = np.zeros((n, 3))  # hand - object (world) at attach time
        self.object_index = np.zeros(n, np.int64)
        self.intent_index = np.zeros(n, np.int64)
        self.t = np.zeros(n, np.int64)
        self.episode_id = np.zeros(n, np.int64)
        self._next_episode_id = 0
        self.training_env_steps = 0

    @property
    def episode_step(self) -> np.ndarray:
        """Control steps into each env's episode (the array itself, as BatchedGraspEnv's)."""
        return self.t

    def set_training_progress(self, env_steps: int) -> None:
        """The trainer's env steps so far (recorded only: the toy has no schedule)."""
        self.training_env_steps = int(env_steps)

    def privileged_observation(self) -> np.ndarray:
        """(N, privileged_dim) float32 of the current state (aligned with the last observation)."""
        target = self._targets_world()[np.arange(self.num_envs), self.intent_index]
        lift = self.obj_pos[:, 2] - self.config.object_rest_height_m
        return np.concatenate([target, self.attached[:, None].astype(np.float64), lift[:, None]],
                              axis=1).astype(np.float32)

    @staticmethod
    def _layout(names: list[tuple[str, int]]) -> list[tuple[str, slice]]:
        out, start = [], 0
        for name, size in names:
            out.append((name, slice(start, start + size)))
            start += size
        return out

    def fingerprint(self) -> dict:
        """What a policy trained here depends on (the toy's settings)."""
        c = self.config
        return {"env": "toy", "episode_steps": c.episode_steps, "action_scale_m": c.action_scale_m,
                "lift_threshold_m": c.lift_threshold_m, "include_object_category": c.include_object_category}

    # --- episode setup -------------------------------------------------------------------
    def _start_episode(self, i: int, obj: int | None, intent: int | None) -> None:
        rng, c = self._rngs[i], self.config
        self.object_index[i] = rng.integers(3) if obj is None else obj
        self.intent_index[i] = rng.integers(2) if intent is None else intent
        xy = rng.normal(0.0, c.position_noise_m, 2)
        self.obj_pos[i] = (xy[0], xy[1], c.object_rest_height_m)
        self.obj_yaw[i] = rng.normal(0.0, c.yaw_noise_rad)
        self.hand[i] = c.hand_home_m
        self.closure[i] = 0.0
        self.attached[i] = False
        self.grasp_offset[i] = 0.0
        self.t[i] = 0
        self.episode_id[i] = self._next_episode_id
        self._next_episode_id += 1

    @staticmethod
    def _index(values, names: tuple[str, ...], i: int) -> int | None:
        if values is None:
            return None
        v = values[i]
        if isinstance(v, str):
            if v not in names:
                raise ValueError(f"unknown name {v!r}; valid: {', '.join(names)}")
            return names.index(v)
        return int(v)

    def reset(self, seeds: np.ndarray, objects=None, intents=None) -> np.ndarray:
        """Start a new episode in every env from its seed; objects/intents (names or indices) optional."""
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.shape[0] != self.num_envs:
            raise ValueError(f"expected {self.num_envs} seeds, got {seeds.shape[0]}")
        for i in range(self.num_envs):
            self._rngs[i] = np.random.default_rng(int(seeds[i]))
            self._start_episode(i, self._index(objects, self.object_names, i),
                                self._index(intents, self.intent_names, i))
        return self._observe()

    # --- geometry ------------------------------------------------------------------------
    def _rot(self) -> np.ndarray:
        c, s = np.cos(self.obj_yaw), np.sin(self.obj_yaw)
        r = np.zeros((self.num_envs, 3, 3))
        r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
        return r

    def _to_obj(self, world: np.ndarray) -> np.ndarray:
        return np.einsum("nji,nj->ni", self._rot(), world - self.obj_pos)

    def _targets_world(self) -> np.ndarray:
        local = TOY_TARGETS_OBJ[self.object_index]  # (N, 2, 3)
        return np.einsum("nij,nkj->nki", self._rot(), local) + self.obj_pos[:, None, :]

    def _observe(self) -> np.ndarray:
        n = self.num_envs
        onehot_obj = np.zeros((n, 3))
        if self.config.include_object_category:
            onehot_obj[np.arange(n), self.object_index] = 1.0
        onehot_intent = np.zeros((n, 2))
        onehot_intent[np.arange(n), self.intent_index] = 1.0
        obs = np.concatenate([self.hand, self.closure[:, None], self.obj_pos,
                              np.stack([np.cos(self.obj_yaw), np.sin(self.obj_yaw)], 1),
                              self.obj_pos - self.hand, onehot_obj, onehot_intent], axis=1)
        return obs.astype(np.float32)

    # --- stepping ------------------------------------------------------------------------
    def step(self, actions: np.ndarray):
        """Advance every env one control step; done envs auto-reset (their obs is the new episode's)."""
        c, n = self.config, self.num_envs
        actions = np.asarray(actions, dtype=np.float64).reshape(n, self.action_dim)
        invalid = ~np.isfinite(actions).all(axis=1)
        actions = np.clip(np.nan_to_num(actions, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)
        self.hand = np.clip(self.hand + actions[:, :3] * c.action_scale_m, [-0.5, -0.5, 0.0], [0.5, 0.5, 0.5])
        self.closure = (actions[:, 3] + 1.0) / 2.0
        closed = self.closure >= 0.5
        # Attach: hand closes near the segment between the two targets.
        local = self._to_obj(self.hand)
        ends = TOY_TARGETS_OBJ[self.object_index]
        seg = ends[:, 1] - ends[:, 0]
        u = np.clip(np.einsum("ni,ni->n", local - ends[:, 0], seg) / np.einsum("ni,ni->n", seg, seg), 0, 1)
        dist_seg = np.linalg.norm(local - (ends[:, 0] + u[:, None] * seg), axis=1)
        new = closed & ~self.attached & (dist_seg <= c.grasp_radius_m)
        self.grasp_offset[new] = self.hand[new] - self.obj_pos[new]
        self.attached = (self.attached | new) & closed
        dropped = ~self.attached & (self.obj_pos[:, 2] > c.object_rest_height_m)
        self.obj_pos[self.attached] = self.hand[self.attached] - self.grasp_offset[self.attached]
        self.obj_pos[self.attached, 2] = np.maximum(self.obj_pos[self.attached, 2], c.object_rest_height_m)
        self.obj_pos[dropped, 2] = c.object_rest_height_m
        lift = self.obj_pos[:, 2] - c.object_rest_height_m
        lifted = self.attached & (lift >= c.lift_threshold_m - 1e-9)
        targets = self._targets_world()
        d_target = np.linalg.norm(self.hand - targets[np.arange(n), self.intent_index], axis=1)
        terms = {
            "reach": 1.0 - np.tanh(10.0 * d_target),
            "lift": np.clip(lift / c.lift_threshold_m, 0.0, 1.0) * self.attached,
            "lifted": lifted.astype(np.float64),
        }
        reward = sum(c.reward_scales.get(k, 0.0) * v for k, v in terms.items())
        self.t += 1
        done = self.t >= c.episode_steps
        grasp_point = np.where(self.attached[:, None],
                               np.einsum("nji,nj->ni", self._rot(), self.grasp_offset), local)
        info = {
            "success": lifted & done,
            "lifted": lifted,
            "grasping": self.attached.copy(),
            "pressing": ~self.attached & (dist_seg <= c.grasp_radius_m),
            "time_limit": done.copy(),
            "diverged": np.zeros(n, bool),
            "invalid_actions": invalid,
            "episode_id": self.episode_id.copy(),
            "object_index": self.object_index.copy(),
            "intent_index": self.intent_index.copy(),
            "grasp_point_obj": grasp_point,
            "dist_to_targets": np.linalg.norm(grasp_point[:, None, :] - ends, axis=2),
            "lift_height_m": lift,
            "finger_qpos": FINGER_LOWER + self.closure[:, None] * (FINGER_UPPER - FINGER_LOWER),
        }
        for i in np.flatnonzero(done):
            self._start_episode(i, None, None)
        return (self._observe(), reward.astype(np.float32),
                {k: v.astype(np.float32) for k, v in terms.items()}, done, info)

    # --- exact resume ----------------------------------------------------------------------
    _STATE_FIELDS = ("hand", "closure", "obj_pos", "obj_yaw", "attached", "grasp_offset",
                     "object_index", "intent_index", "t", "episode_id")

    def state_dict(self) -> dict[str, np.ndarray]:
        """Full env state as numpy arrays (no pickle), for exact resume."""
        state = {k: getattr(self, k).copy() for k in self._STATE_FIELDS}
        state["rngs"] = np.stack([_rng_to_array(r) for r in self._rngs])
        state["next_episode_id"] = np.array(self._next_episode_id)
        return state

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict`."""
        for k in self._STATE_FIELDS:
            setattr(self, k, np.array(state[k]))
        self._rngs = [_rng_from_array(a) for a in state["rngs"]]
        self._next_episode_id = int(np.asarray(state["next_episode_id"]).reshape(-1)[0])


class ScriptedToyPolicy:
    """TEST POLICY for :class:`ToyGraspEnv`: go to a chosen target, close, lift. Same API as Policy.

    ``target_choice[object_index]`` is "intent" (the commanded intent's target), "use", "handoff"
    or "skip" (stays open at home: never succeeds), so the evaluation harness has known answers.
    """

    def __init__(self, env: ToyGraspEnv, target_choice: dict[int, str]):
        self.env = env
        self.target_choice = target_choice

    def reset(self, mask=None) -> None:
        """Stateless: nothing to reset."""

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Scripted action from the observation (uses the toy's known target table)."""
        lay = dict(self.env.observation_layout)
        hand, obj = obs[:, lay["hand_pos"]], obs[:, lay["object_pos"]]
        cos_sin = obs[:, lay["object_yaw_cos_sin"]]
        obj_idx = obs[:, lay["object_onehot"]].argmax(1)
        intent = obs[:, lay["intent_onehot"]].argmax(1)
        act = np.zeros((obs.shape[0], 4), np.float32)
        scale = self.env.config.action_scale_m
        for i in range(obs.shape[0]):
            choice = self.target_choice[int(obj_idx[i])]
            if choice == "skip":
                act[i, 3] = -1.0
                continue
            k = {"intent": int(intent[i]), "use": 0, "handoff": 1}[choice]
            c, s = cos_sin[i]
            local = TOY_TARGETS_OBJ[obj_idx[i], k]
            target = obj[i] + np.array([c * local[0] - s * local[1], s * local[0] + c * local[1], local[2]])
            near = np.linalg.norm(hand[i] - target) < 1e-4
            closed = obs[i, lay["hand_closure"]][0] >= 0.5
            lifting = obj[i, 2] > self.env.config.object_rest_height_m + 1e-6
            if lifting or (closed and near):
                act[i] = (0.0, 0.0, 1.0, 1.0)
            elif near:
                act[i] = (0.0, 0.0, 0.0, 1.0)
            else:
                act[i, :3] = np.clip((target - hand[i]) / scale, -1.0, 1.0)
                act[i, 3] = -1.0
        return act
