"""The offscreen GL backend is chosen only where it can load (else `import mujoco` itself breaks)."""

import ctypes.util

from tog_sim import offscreen


def test_osmesa_is_the_default_only_where_libosmesa_is_installed(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    assert offscreen.default_offscreen_gl() is None
    import os

    assert "MUJOCO_GL" not in os.environ and "PYOPENGL_PLATFORM" not in os.environ
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: "libOSMesa.so.8" if name == "OSMesa" else None)
    assert offscreen.default_offscreen_gl() == "osmesa"
    assert os.environ["MUJOCO_GL"] == os.environ["PYOPENGL_PLATFORM"] == "osmesa"


def test_a_backend_the_user_chose_is_kept(monkeypatch):
    import os

    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: "libOSMesa.so.8")
    assert offscreen.default_offscreen_gl() == "egl"
    assert os.environ["PYOPENGL_PLATFORM"] == "egl"
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    monkeypatch.delenv("PYOPENGL_PLATFORM")
    assert offscreen.default_offscreen_gl() == "glfw" and "PYOPENGL_PLATFORM" not in os.environ
