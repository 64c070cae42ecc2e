"""MuJoCo's warnings through Python logging, not into a MUJOCO_LOG.TXT in the working directory.

Without a user handler MuJoCo appends every warning (``Nan, Inf or huge value in QACC``,
``Inertia matrix is too close to singular``) to ``MUJOCO_LOG.TXT`` in whatever directory the
process runs in, where nobody reads it. Importing this module (tog_sim.scene does, so every
model built by tog_sim has it) installs one process-wide handler, once: each warning is logged
as WARNING on the ``tog_sim.mujoco`` logger and counted. ``warning_count()`` is that count for
the process (a node can publish it); MuJoCo's per-data counters (``MjData.warning``) stay as
they are and are what the env reads per env.
"""

from __future__ import annotations

import logging
import threading

import mujoco

LOGGER = logging.getLogger("tog_sim.mujoco")

_lock = threading.Lock()
_count = [0]


def _on_warning(message: str) -> None:
    with _lock:
        _count[0] += 1
    LOGGER.warning("MuJoCo: %s", message.strip())


def warning_count() -> int:
    """MuJoCo warnings reported in this process since the handler was installed."""
    with _lock:
        return _count[0]


def install() -> None:
    """Route MuJoCo's warnings to the ``tog_sim.mujoco`` logger (idempotent)."""
    mujoco.set_mju_user_warning(_on_warning)


install()
