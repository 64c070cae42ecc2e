"""The action map: policy actions in [-1, 1] -> the commands the graph carries. No MuJoCo.

One object serves the trainer's env, the policy node and the decoder node:

    amap = ActionMap.from_config(env_config, decoder)
    clean = amap.sanitize(actions)                       # the one clip; NaN/inf -> 0, counted
    cmd = amap.commands(clean.actions)                   # palm displacement (N, 6) + hand command
    wire = amap.wire_displacement(cmd.displacement)      # what the OSC applies after the twist round trip
    targets = amap.finger_targets(cmd.hand)              # float32 wire rounding, decode, NaN -> open, clip

Layout: a[0:3] palm position displacement (x ``position_scale_m`` metres per control step),
a[3:6] palm axis-angle displacement (x ``rotation_scale_rad``), both in the base frame and relative
to the current palm pose; a[6:] the hand: 16 finger joint targets mapped linearly onto their
ranges (joint mode) or a synergy latent mapped onto the decoder's latent box (pca / vae mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import commands
from . import constants as C
from .decoders import (
    FINGER_LOWER_RAD,
    FINGER_UPPER_RAD,
    LinearStandInDecoder,
    check_decoder,
    finger_targets_from_latent,
)


@dataclass(frozen=True)
class SanitizedActions:
    """Actions after the one clip: (N, action_dim) in [-1, 1], and per env the number of entries
    that were not finite (set to 0) and that lay outside [-1, 1] (clipped)."""

    actions: np.ndarray
    invalid: np.ndarray
    clipped: np.ndarray


@dataclass(frozen=True)
class ArmHandCommands:
    """One control step's commands: palm displacement (N, 6) [m, axis-angle rad] and the hand
    command: synergy latent (N, latent_dim) in pca/vae mode, finger joint targets (N, 16) rad in joint mode."""

    displacement: np.ndarray
    hand: np.ndarray


class ActionMap:
    """Policy action <-> graph commands (see the module docstring)."""

    def __init__(self, hand_action_mode: str, decoder=None, position_scale_m: float = 0.05,
                 rotation_scale_rad: float = 0.25, control_hz: float = 25.0):
        if hand_action_mode not in ("joint", "pca", "vae"):
            raise ValueError(f"hand_action_mode must be joint, pca or vae, got {hand_action_mode!r}")
        self.hand_action_mode = hand_action_mode
        self.position_scale_m = position_scale_m
        self.rotation_scale_rad = rotation_scale_rad
        self.control_period_s = 1.0 / control_hz
        if hand_action_mode == "joint":
            self.decoder = None
            hand_dim, hand_name = len(C.FINGER_JOINT_NAMES), "finger_joint_targets"
        else:
            check_decoder(decoder)
            self.decoder = decoder
            hand_dim, hand_name = int(decoder.latent_dim), "synergy_latent"
        self.layout: list[tuple[str, slice]] = [
            ("palm_displacement_position", slice(0, 3)),
            ("palm_displacement_rotation", slice(3, 6)),
            (hand_name, slice(6, 6 + hand_dim)),
        ]
        """(name, slice) of every action field (the checkpoint carries this)."""
        self.action_dim = 6 + hand_dim

    @classmethod
    def from_config(cls, config, decoder=None) -> ActionMap:
        """From an EnvConfig; synergy modes without a decoder get the named linear stand-in."""
        if config.hand_action_mode != "joint" and decoder is None:
            decoder = LinearStandInDecoder(config.stand_in_latent_dim)
        return cls(config.hand_action_mode, decoder, config.action_position_scale_m,
                   config.action_rotation_scale_rad, config.control_hz)

    def sanitize(self, actions: np.ndarray) -> SanitizedActions:
        """The one clip: non-finite entries become 0, everything is clipped to [-1, 1]; shape checked."""
        a = np.asarray(actions, dtype=float)
        if a.ndim != 2 or a.shape[1] != self.action_dim:
            raise ValueError(f"actions must have shape (N, {self.action_dim}), got {a.shape}")
        finite = np.isfinite(a)
        a = np.where(finite, a, 0.0)
        clipped = (np.abs(a) > 1.0).sum(axis=1)
        return SanitizedActions(np.clip(a, -1.0, 1.0), (~finite).sum(axis=1), clipped)

    def commands(self, actions: np.ndarray) -> ArmHandCommands:
        """Commands of sanitized actions (N, action_dim) in [-1, 1] (not clipped again here)."""
        a = np.asarray(actions, dtype=float)
        displacement = np.concatenate(
            [a[:, 0:3] * self.position_scale_m, a[:, 3:6] * self.rotation_scale_rad], axis=1)
        unit = (a[:, 6:] + 1.0) / 2.0
        if self.decoder is None:
            return ArmHandCommands(displacement, FINGER_LOWER_RAD + unit * (FINGER_UPPER_RAD - FINGER_LOWER_RAD))
        low, high = np.asarray(self.decoder.latent_low), np.asarray(self.decoder.latent_high)
        return ArmHandCommands(displacement, low + unit * (high - low))

    def wire_displacement(self, displacement: np.ndarray) -> np.ndarray:
        """The displacement the OSC node applies after the twist round trip (bit-identical to the graph)."""
        return commands.wire_displacement(displacement, self.control_period_s)

    def twist(self, displacement: np.ndarray) -> np.ndarray:
        """The twist (m/s, rad/s) the policy node publishes for a displacement."""
        return commands.displacement_to_twist(displacement, self.control_period_s)

    def finger_targets(self, hand: np.ndarray) -> np.ndarray:
        """Finger joint targets (N, 16) rad of a hand command. Synergy modes round the latent to
        float32 (the SynergyCommand wire type) and decode with ``finger_targets_from_latent`` (NaN ->
        open hand, clip to limits), the step the decoder node runs; joint mode clips to the limits."""
        if self.decoder is None:
            return np.clip(np.asarray(hand, dtype=float), FINGER_LOWER_RAD, FINGER_UPPER_RAD)
        return finger_targets_from_latent(self.decoder, np.asarray(hand).astype(np.float32))

    def wire_latent(self, hand: np.ndarray) -> np.ndarray:
        """The latent as the graph carries it (float32)."""
        return np.asarray(hand).astype(np.float32)

    def hand_targets(self, hand_actions: np.ndarray) -> np.ndarray:
        """Finger joint targets (N, 16) rad for hand actions (N, hand_dim) in [-1, 1]."""
        a = np.asarray(hand_actions, dtype=float)
        full = np.concatenate([np.zeros((a.shape[0], 6)), a], axis=1)
        return self.finger_targets(self.commands(np.clip(full, -1.0, 1.0)).hand)
