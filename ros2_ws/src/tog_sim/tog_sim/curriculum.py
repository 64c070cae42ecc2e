"""Start-state curriculum: some training episodes begin with the open hand above the target.

PPO without demonstrations rarely reaches the closing-then-lifting sequence from the nominal
start (the hand learns to press onto the target first, ``docs/decisions.md``). A start-state
curriculum computed from geometry (no action labels, no demonstrator) lets a share of the
training episodes begin at a pre-grasp pose: the palm site ``height`` above the intent's target,
palm down, the palm's y axis along the grasped part (``scripted.palm_down_rotation``), the arm
placed there by inverse kinematics (``tog_sim.ik``). The share decays linearly to 0 over
``anneal_env_steps`` training env steps, so the last part of training starts every episode
from the nominal start; evaluation and validation always start from the nominal start
(``pregrasp_fraction: 0``).

The same config can weight how often each object x intent cell is drawn for a training episode
(``cell_weights``): more episodes of a cell that lags the others. Evaluation and validation pin
their cells, so the weights never touch them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .constants import INTENTS
from .objects import OBJECT_NAMES

START_AIMS = ("target", "part_grasp")
"""Values of ``StartCurriculumConfig.aim``."""

MAX_START_DEPTH_M = 0.02
"""Deepest pre-grasp start below the intent's target (m): the parts' radii are 13-25 mm."""


@dataclass(frozen=True)
class StartCurriculumConfig:
    """Share of training episodes that start at a geometric pre-grasp pose, and its schedule."""

    pregrasp_fraction: float = 0.0
    """Share of episodes that start at the pre-grasp pose at training step 0 (0 = off: every
    episode starts from the nominal arm pose)."""
    anneal_env_steps: int = 0
    """The share decays linearly to 0 over this many training env steps (0 = constant)."""
    anneal_start_env_steps: int = 0
    """The training env step the schedule starts from: the share is ``pregrasp_fraction`` up to it
    and decays over the ``anneal_env_steps`` after it. A later stage of a warm-started run, whose
    step counter carries on, restarts the curriculum with it (0: from the start of training)."""
    object_scale: dict[str, float] = field(default_factory=dict)
    """Per target object, a factor on the share (capped at 1); objects not named keep factor 1.
    For a stage that aims the pre-grasp starts at the objects the policy fails on (the factors
    are chosen from a measured evaluation and stated in the run's config)."""
    cell_scale: dict[str, float] = field(default_factory=dict)
    """Per object and intent, keyed ``"<object>/<intent>"`` (e.g. ``"light_bulb/handoff"``), a
    further factor on the share (after ``object_scale``, capped at 1); cells not named keep factor
    1. For a stage aimed at one intent of an object: a policy that lifts the bulb by the same part
    whatever the intent fails only one of its two cells (docs/decisions.md)."""
    height_range_m: tuple[float, float] = (0.04, 0.10)
    """Palm-site height above the target at the start, drawn uniformly (m). The low end may be
    below the target (down to ``-MAX_START_DEPTH_M``): the scripted grasp closes with the palm site
    8-12 mm below it, where the open hand still clears the part; a start that would touch anything
    falls back to the nominal start (``placement.ObjectPlacer.place_at_pregrasp``)."""
    position_noise_m: float = 0.01
    """Std of the horizontal offset of the start pose from above the target (m)."""
    yaw_noise_rad: float = 0.15
    """Std of the yaw offset of the start pose from the part's axis (rad)."""
    aim: str = "target"
    """Where the start pose is centred: ``"target"`` (above the intent's target) or
    ``"part_grasp"`` (above the scripted grasp's centre for the part: the target shifted in the
    palm plane by ``grasp_geometry.PART_GRASP_OFFSET_M``). Above the flashlight body's target the palm
    rests on the wider head and the fingers cannot reach around the body; the scripted grasp's
    centre, 1 cm along the axis, clears it."""

    cell_weights: dict[str, float] = field(default_factory=dict)
    """Per object and intent (``"<object>/<intent>"``), the relative weight of drawing that cell for
    an episode whose object or intent is not pinned; cells not named weigh 1 ({}: uniform, drawn
    as without weights). Unlike the factors above it moves episodes between cells, whatever their
    start."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.pregrasp_fraction <= 1.0:
            raise ValueError(f"pregrasp_fraction must be in [0, 1], got {self.pregrasp_fraction}")
        if self.anneal_env_steps < 0:
            raise ValueError(f"anneal_env_steps must be >= 0, got {self.anneal_env_steps}")
        low, high = self.height_range_m
        if not -MAX_START_DEPTH_M <= low <= high:
            raise ValueError(f"height_range_m must satisfy {-MAX_START_DEPTH_M} <= low <= high, got {self.height_range_m}")
        if self.position_noise_m < 0 or self.yaw_noise_rad < 0:
            raise ValueError("position_noise_m and yaw_noise_rad must be >= 0")
        if self.aim not in START_AIMS:
            raise ValueError(f"aim must be one of {', '.join(START_AIMS)}, got {self.aim!r}")
        if self.anneal_start_env_steps < 0:
            raise ValueError(f"anneal_start_env_steps must be >= 0, got {self.anneal_start_env_steps}")
        for name, factor in self.object_scale.items():
            if name not in OBJECT_NAMES:
                raise ValueError(f"object_scale names unknown object {name!r}; valid: {', '.join(OBJECT_NAMES)}")
            if not factor >= 0.0:  # also rejects NaN
                raise ValueError(f"object_scale[{name!r}] must be >= 0, got {factor}")
        cells = [f"{o}/{i}" for o in OBJECT_NAMES for i in INTENTS]
        for cell, factor in self.cell_scale.items():
            if cell not in cells:
                raise ValueError(f"cell_scale names unknown cell {cell!r}; valid: {', '.join(cells)}")
            if not factor >= 0.0:
                raise ValueError(f"cell_scale[{cell!r}] must be >= 0, got {factor}")
        for cell, weight in self.cell_weights.items():
            if cell not in cells:
                raise ValueError(f"cell_weights names unknown cell {cell!r}; valid: {', '.join(cells)}")
            if not 0.0 <= weight < float("inf"):
                raise ValueError(f"cell_weights[{cell!r}] must be a finite number >= 0, got {weight}")
        if self.cell_weights and not any(self.cell_weights.get(c, 1.0) > 0 for c in cells):
            raise ValueError("cell_weights leaves no cell to draw: give at least one a weight > 0")

    def cell_weight_table(self) -> np.ndarray | None:
        """(objects, intents) weights of ``cell_weights`` in OBJECT_NAMES x INTENTS order, or None
        when none is set (cells are then drawn uniformly, as they always were)."""
        if not self.cell_weights:
            return None
        return np.array([[float(self.cell_weights.get(f"{o}/{i}", 1.0)) for i in INTENTS] for o in OBJECT_NAMES])

    def fraction_at(self, env_steps: int, object_name: str | None = None, intent: str | None = None) -> float:
        """The pre-grasp share after ``env_steps`` training env steps (for ``object_name``, with its
        ``object_scale`` factor, and for its ``intent`` too, with the ``cell_scale`` factor)."""
        if self.pregrasp_fraction == 0.0:
            return 0.0
        share = self.pregrasp_fraction
        if self.anneal_env_steps > 0:
            elapsed = max(0, env_steps - self.anneal_start_env_steps)
            share *= max(0.0, 1.0 - elapsed / self.anneal_env_steps)
        if object_name is not None:
            share *= self.object_scale.get(object_name, 1.0)
            if intent is not None:
                share *= self.cell_scale.get(f"{object_name}/{intent}", 1.0)
            share = min(1.0, share)
        return share
