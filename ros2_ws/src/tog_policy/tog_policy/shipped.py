"""Where the shipped policy lives: the checkpoint directory the grasp node and ``make eval`` load by default."""

from __future__ import annotations

from pathlib import Path

SHIPPED_POLICY_DIR = Path(__file__).resolve().parent / "policies" / "default"
"""The shipped checkpoint directory (weights, normalizer, configs, layouts, evaluation report)."""


def default_checkpoint_dir() -> Path:
    """The shipped policy's checkpoint directory (it may not exist before the first training run)."""
    return SHIPPED_POLICY_DIR
