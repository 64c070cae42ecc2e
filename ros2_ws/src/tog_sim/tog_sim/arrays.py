"""Small numpy helpers for the env's per-step path, fast at batch size 1.

The graph's sim steps the trainer's env one control step at a time (``tog_sim.graph``), so
per-call overheads of numpy functions built for large arrays show up in every lockstep step
(``np.nan_to_num`` costs ~15-30 us per call on a handful of values, and a step called
it 13 times, and measure() three more). ROS-free.
"""

from __future__ import annotations

import numpy as np


def nan_to_num(x, nan: float = 0.0, posinf: float | None = None, neginf: float | None = None) -> np.ndarray:
    """``np.nan_to_num(x, nan=nan, posinf=posinf, neginf=neginf)``, the same values and a new
    array, with a fast path: an all-finite array is copied as it is (numpy's version builds the
    masks and replacements whatever the values)."""
    a = np.asarray(x)
    if np.isfinite(a).all():
        return a.copy()
    return np.nan_to_num(a, nan=nan, posinf=posinf, neginf=neginf)
