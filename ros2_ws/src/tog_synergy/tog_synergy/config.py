"""Configuration of the synergy pipeline: generator, models and the pipeline (tog_sim.config loader).

Defaults live here; the committed YAML in ``tog_synergy/config/`` holds the values the default
artifacts were built with. Unknown keys are rejected with the list of valid ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent / "config"
DEFAULT_PIPELINE_CONFIG = CONFIG_DIR / "pipeline.yaml"


def _default_placement() -> dict[str, dict[str, dict[str, float]]]:
    return {
        "hammer": {"use": {"handle": 1.0}, "handoff": {"head": 0.75, "handle": 0.25}},
        "flashlight": {"use": {"body": 0.65, "head": 0.35}, "handoff": {"head": 0.65, "body": 0.35}},
        "light_bulb": {"use": {"glass": 0.65, "base": 0.35}, "handoff": {"base": 0.65, "glass": 0.35}},
    }


def _default_part_grasp_types() -> dict[str, dict[str, float]]:
    return {
        "hammer/handle": {"medium_wrap": 0.7, "lateral_pinch": 0.15, "tripod": 0.15},
        "hammer/head": {"medium_wrap": 0.35, "palmar_pinch": 0.25, "tripod": 0.25, "lateral_pinch": 0.15},
        "flashlight/body": {"medium_wrap": 0.45, "large_diameter": 0.25, "tripod": 0.15, "palmar_pinch": 0.15},
        "flashlight/head": {"large_diameter": 0.35, "precision_sphere": 0.25, "tripod": 0.25, "medium_wrap": 0.15},
        "light_bulb/glass": {"precision_sphere": 0.4, "tripod": 0.35, "palmar_pinch": 0.25},
        "light_bulb/base": {"palmar_pinch": 0.35, "tripod": 0.35, "lateral_pinch": 0.30},
    }


def _default_family_grasp_types() -> dict[str, dict[str, float]]:
    return {
        "thin_cylinder": {"palmar_pinch": 0.35, "lateral_pinch": 0.30, "tripod": 0.35},
        "medium_cylinder": {"medium_wrap": 0.5, "tripod": 0.25, "palmar_pinch": 0.25},
        "large_cylinder": {"large_diameter": 0.6, "precision_sphere": 0.2, "tripod": 0.2},
        "small_sphere": {"tripod": 0.5, "palmar_pinch": 0.5},
        "large_sphere": {"power_sphere": 0.55, "precision_sphere": 0.45},
        "box": {"medium_wrap": 0.3, "lateral_pinch": 0.2, "palmar_pinch": 0.25, "tripod": 0.25},
    }


@dataclass(frozen=True)
class GeneratorConfig:
    """The synthetic human-grasp generator (writes the ContactPose layout)."""

    seed: int = 0
    """Seed of every random draw; the same seed gives byte-identical annotation files."""
    n_participants: int = 50
    """Participants (ContactPose has 50); each grasps every object once per intent."""
    left_handed_participants: tuple[int, ...] = (7, 23)
    """Participants (1-based) who grasp with the left hand only (their right hand is missing)."""
    hand_length_mean_m: float = 0.185
    """Mean hand length (m), wrist crease to middle fingertip (adult population mean)."""
    hand_length_std_m: float = 0.011
    """Between-participant standard deviation of hand length (m)."""
    contact_tolerance_m: float = 0.003
    """Every touching fingertip ends within this distance of the surface (m), never inside."""
    fingertip_gap_m: float = 0.0015
    """Distance from the surface (m) at which a closing fingertip stops."""
    palm_gap_m: float = 0.002
    """Gap between the palm skin and the surface in palm-placed (power) grasps (m)."""
    moving_fraction: float = 0.15
    """Fraction of hands written as 'moving' (joints relative to the hand root, per-frame hTo)."""
    two_handed_fraction: float = 0.08
    """Fraction of recordings on the large diversity shapes that are two-handed."""
    frames_per_recording: int = 3
    """Frames written per recording (the grasp is static relative to the object)."""
    approach_tilt_std_rad: float = 0.2
    """Standard deviation of the palm normal's tilt away from the surface normal (rad)."""
    roll_std_rad: float = 0.25
    """Standard deviation of the hand's roll about the approach axis in power grasps (rad)."""
    style_std: float = 0.06
    """Relative standard deviation of per-grasp joint amplitudes and warps (grasp-to-grasp style)."""
    max_attempts: int = 600
    """Placements tried per grasp type; then the cell's next most likely type is used (and recorded)."""
    include_diversity_shapes: bool = True
    """Also grasp the extra primitive shapes (cylinders, spheres, boxes) for posture diversity."""
    placement: dict[str, dict[str, dict[str, float]]] = field(default_factory=_default_placement)
    """object -> intent -> part -> probability: where people grasp each object for each intent."""
    part_grasp_types: dict[str, dict[str, float]] = field(default_factory=_default_part_grasp_types)
    """'object/part' -> grasp type -> probability for the three task objects."""
    family_grasp_types: dict[str, dict[str, float]] = field(default_factory=_default_family_grasp_types)
    """Diversity shape family -> grasp type -> probability."""

    def __post_init__(self) -> None:
        if self.n_participants < 1:
            raise ValueError("n_participants must be >= 1")
        if not 0 < self.fingertip_gap_m < self.contact_tolerance_m:
            raise ValueError("fingertip_gap_m must lie in (0, contact_tolerance_m)")
        for name, mix in [*self.part_grasp_types.items(), *self.family_grasp_types.items()]:
            _check_mix(f"grasp types of {name}", mix)
        for obj, intents in self.placement.items():
            for intent, mix in intents.items():
                _check_mix(f"placement of {obj}/{intent}", mix)


def _check_mix(where: str, mix: dict[str, float]) -> None:
    total = sum(mix.values())
    if abs(total - 1.0) > 1e-6 or any(v < 0 for v in mix.values()):
        raise ValueError(f"{where}: probabilities must be >= 0 and sum to 1, got {mix} (sum {total})")


@dataclass(frozen=True)
class VAEConfig:
    """The VAE synergy model (after Dimou et al., ICRA 2021) and its training."""

    encoder_hidden: tuple[int, ...] = (128, 128)
    """Encoder MLP hidden widths (the reference code: 128, 128)."""
    decoder_hidden: tuple[int, ...] = (96,)
    """Decoder MLP hidden widths. One layer of 96, not the reference's mirrored 128-128, so a batch
    of 4096 decodes stays under 1 ms on 2 CPU cores (measured at d=2: (64, 64) held-out RMSE 0.0646
    rad / 1.1 ms under load; (96,) 0.0678 rad / 0.55 ms; PCA 0.1095 rad)."""
    epochs: int = 300
    """Passes over the training postures."""
    batch_size: int = 128
    """Minibatch size."""
    learning_rate: float = 2e-3
    """Adam learning rate (decayed by cosine to 5% over training)."""
    beta_max: float = 0.02
    """Peak KL weight of the cyclical schedule (loss = MSE on normalized joints + beta KL)."""
    beta_cycles: int = 4
    """Cycles of the cyclical KL schedule (Fu et al., NAACL 2019): ramp over half a cycle, hold."""
    final_beta_fraction: float = 0.25
    """Fraction of training at the end spent at beta_max without cycling (a stable final model)."""
    conditional: bool = False
    """Condition encoder and decoder on the object one-hot (tog_synergy.models.CONDITION_NAMES)."""
    seed: int = 0
    """Seed of initialization and minibatch order."""
    latent_bound_quantile: float = 0.01
    """Latent bounds are the [q, 1-q] quantiles of the training codes, widened by latent_bound_margin."""
    latent_bound_margin: float = 0.1
    """Relative widening of the latent bounds."""


@dataclass(frozen=True)
class PCAConfig:
    """The PCA (eigengrasp) synergy model."""

    latent_bound_quantile: float = 0.01
    """Latent bounds are the [q, 1-q] quantiles of the training scores, widened by latent_bound_margin."""
    latent_bound_margin: float = 0.1
    """Relative widening of the latent bounds."""


@dataclass(frozen=True)
class PipelineConfig:
    """The whole synergy pipeline: data, retargeting, targets, models, report."""

    data_source: str = "synthetic"
    """'synthetic' (generate into <out>/dataset) or 'contactpose' (read contactpose_root)."""
    contactpose_root: str = ""
    """Root of a downloaded ContactPose (used when data_source is 'contactpose')."""
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    """The synthetic generator."""
    vae: VAEConfig = field(default_factory=VAEConfig)
    """The VAE models."""
    pca: PCAConfig = field(default_factory=PCAConfig)
    """The PCA models."""
    latent_dims: tuple[int, ...] = (1, 2, 3, 4, 5)
    """Latent dimensions trained for both model kinds."""
    conditional_latent_dims: tuple[int, ...] = (2,)
    """Latent dimensions of the additional object-conditioned VAE."""
    holdout_fraction: float = 0.2
    """Fraction of participants whose grasps are held out for the metrics."""
    split_seed: int = 0
    """Seed of the participant split."""
    kmeans_seed: int = 0
    """random_state of the k-means target clustering."""
    smoothness_grid_points: int = 10
    """Grid points per latent axis for the smoothness metric."""
    torch_threads: int = 1
    """torch threads while training (1 keeps results bit-for-bit reproducible)."""
    pregrasp_fraction: float = 0.1
    """Open-hand (pre-grasp) postures added to the PCA / VAE training set, as a fraction of its
    human grasps. Human grasp data (ContactPose too) holds only closed grasps, so without them no
    latent decodes to a hand open enough to reach around an object: measured with the scripted
    arm motion over a 5 x 5 latent grid, 0 of 150 descents lifted anything, against 41 of 150
    when the hand approached open. 0 trains on the human grasps alone, as the paper does.
    The metrics (held-out RMSE, smoothness) are always on human grasps only."""
    pregrasp_flexion_max_rad: float = 0.15
    """Pre-grasp postures: each finger flexion joint uniform in [0, this] rad, the thumb
    abduction uniform within this of its upper limit (swung in front of the palm)."""
    pregrasp_seed: int = 0
    """Seed of the pre-grasp posture draws."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.pregrasp_fraction < 1.0:
            raise ValueError(f"pregrasp_fraction must be in [0, 1), got {self.pregrasp_fraction}")
        if self.data_source not in ("synthetic", "contactpose"):
            raise ValueError(f"data_source must be 'synthetic' or 'contactpose', got {self.data_source!r}")
        if not 0.0 < self.holdout_fraction < 1.0:
            raise ValueError("holdout_fraction must lie in (0, 1)")
        if any(d < 1 for d in self.latent_dims):
            raise ValueError("latent_dims must be >= 1")
