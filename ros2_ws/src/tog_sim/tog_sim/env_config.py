"""The grasp env's configuration: one frozen dataclass, defaults in code, values from YAML.

Kept apart from the env (``tog_sim.env``) so that the graph's nodes, the policy runner and the
tools that only read or validate a configuration do not import the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

from .curriculum import StartCurriculumConfig
from .osc import OSCConfig
from .randomization import RandomizationConfig
from .rewards import RewardScales
from .scene import PhysicsConfig

__all__ = ["EnvConfig"]


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of the batched grasp env (defaults chosen by measurement: ``benchmarks/bench_sim.py``)."""

    control_hz: float = 25.0
    """Policy / OSC rate (Hz, at most 60); the physics substeps = 1 / (control_hz * timestep_s)."""
    episode_s: float = 5.0
    """Episode length in simulated seconds (the paper authors: 5 s)."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """MuJoCo solver settings and hand servo gains."""
    osc: OSCConfig = field(default_factory=OSCConfig)
    """Operational space controller gains."""
    reward: RewardScales = field(default_factory=RewardScales)
    """Reward term weights."""
    hand_action_mode: Literal["joint", "pca", "vae"] = "joint"
    """Hand action space: 16 finger joint targets, or a synergy latent decoded by a decoder."""
    stand_in_latent_dim: int = 2
    """Latent size of LinearStandInDecoder, used when mode is pca/vae and no decoder is given."""
    action_position_scale_m: float = 0.05
    """Palm position displacement for an action of 1 (m per control step)."""
    action_rotation_scale_rad: float = 0.25
    """Palm rotation displacement for an action of 1 (rad per control step)."""
    object_position_noise_m: float = 0.02
    """Std of the Gaussian noise added to the target object's spawn x and y (m)."""
    object_yaw_noise_rad: float = 0.3
    """Std of the Gaussian noise added to the target object's spawn yaw (rad)."""
    observation: Literal["point", "paper"] = "point"
    """Observation profile. ``paper``: the paper's observation (robot state, palm pose, object pose,
    the object in the palm frame, category and intent one-hots) without the grasp point, so only the
    intent tells the policy where to grasp; sets ``observe_intent_target`` False (the critic still
    reads the point through ``privileged_observation``). ``point``: the grasp point observed too
    (the retired point-observing policy's layout), or whatever ``observe_intent_target`` says."""
    observe_object_category: bool = True
    """Include the object one-hot in the observation (the paper's ablation removes it)."""
    observe_intent_target: bool = True
    """Include the intent's grasp target point (target_pos, target_rel_palm) in the observation.
    The paper's policy does not observe it; without it, only the category and the intent tell the
    policy where to grasp (the ablation arm vae_d2_no_category_no_target). A checkpoint's
    fingerprint holds it through its observation layout."""
    observe_object_height_above_rest: bool = False
    """Measure the observed object z from the object's own resting height, not the table frame's
    origin (``tog_sim.observation``): at rest every category then reads z = 0, so the pose does
    not give away the category that the no-category arm hides (with observe_object_category
    off). The fields are renamed, so a checkpoint's fingerprint tells the layouts apart."""
    targets_path: str = ""
    """Grasp targets file (JSON/YAML: {object: {intent: [x, y, z]}}, object frame, m), a path or
    package://<package>/<path> (e.g. package://tog_synergy/artifacts/targets.json, the synergy
    pipeline's k-means targets); "" = the geometric placeholder targets of tog_sim.objects."""
    lift_threshold_m: float = 0.245
    """Lift above the resting height that counts as lifted (m; authors: z > 0.45 from 0.205)."""
    success_hold_s: float = 0.5
    """The object must stay lifted over this final stretch of the episode (s)."""
    divergence_penetration_m: float = 0.02
    """A contact deeper than this marks the env diverged (m)."""
    divergence_qvel: float = 100.0
    """A joint speed above this marks the env diverged (rad/s or m/s)."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Per-env domain randomization drawn at every reset (training and robustness evaluation
    only; off by default; ``tog_sim.randomization``). Not in a checkpoint's fingerprint: a policy
    trained with it runs in the nominal graph."""
    start_curriculum: StartCurriculumConfig = field(default_factory=StartCurriculumConfig)
    """Start-state curriculum (training only; off by default): a share of episodes starts with the
    open hand above the target (``tog_sim.curriculum``). Evaluation always starts nominal."""

    runtime_fields: ClassVar[tuple[str, ...]] = ("reward", "start_curriculum")
    """The fields a running env can swap (``BatchedGraspEnv.set_config``; a training config's
    ``stages``): every other field shapes the model, the spaces or the checkpoint's fingerprint."""

    def __post_init__(self) -> None:
        if self.observation not in ("point", "paper"):
            raise ValueError(f"unknown observation profile {self.observation!r}; valid: point, paper")
        if self.observation == "paper":
            object.__setattr__(self, "observe_intent_target", False)
        if not 0.0 < self.control_hz <= 60.0:
            raise ValueError(f"control_hz must be in (0, 60], got {self.control_hz}")
        ratio = 1.0 / (self.control_hz * self.physics.timestep_s)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"1 / (control_hz * timestep_s) = {ratio:.4f} must be a whole number of substeps; "
                f"pick e.g. control_hz {1.0 / (10 * self.physics.timestep_s):g} for 10 substeps"
            )
        if self.episode_s * self.control_hz < 1:
            raise ValueError("episode_s must cover at least one control step")
        if self.stand_in_latent_dim < 1:
            raise ValueError("stand_in_latent_dim must be >= 1")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(1.0 / (self.control_hz * self.physics.timestep_s)))

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_s * self.control_hz))
