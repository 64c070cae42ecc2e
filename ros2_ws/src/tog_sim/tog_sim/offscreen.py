"""Choose MuJoCo's offscreen OpenGL backend before ``mujoco`` is imported.

MuJoCo imports its renderer, and with it PyOpenGL for the backend named by ``MUJOCO_GL``, when
the ``mujoco`` package is imported. Naming ``osmesa`` on a machine without libOSMesa therefore
breaks ``import mujoco`` itself, not just rendering. So osmesa is the default only where the
library is installed (Debian: ``apt-get install libosmesa6``); elsewhere MUJOCO_GL stays unset,
the simulation runs, and creating a renderer fails later with an error the caller can report.
"""

from __future__ import annotations

import ctypes.util
import os

INSTALL_HINT = "install libosmesa6 (apt-get install libosmesa6) or set MUJOCO_GL=egl where a GPU exists"


def default_offscreen_gl() -> str | None:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM`` to match) to ``osmesa`` when unset and libOSMesa
    is installed; returns the backend in effect (None: none chosen). Call before importing mujoco."""
    if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "osmesa"
    backend = os.environ.get("MUJOCO_GL")
    if backend in ("osmesa", "egl"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend
