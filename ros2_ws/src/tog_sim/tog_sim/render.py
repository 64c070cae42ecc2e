"""Offscreen picture of the scene: ``python -m tog_sim.render --out scene.png``.

Renders the workspace camera (robot, table, the three objects) 4.5 s into the scripted grasp
of the hammer by its handle (no spawn noise), so the picture shows the hammer lifted in the hand. Needs an OpenGL backend: on these machines
``MUJOCO_GL=osmesa`` (Debian package libosmesa6) or ``MUJOCO_GL=egl`` where a GPU exists;
this module defaults MUJOCO_GL to osmesa when it is unset and libOSMesa is installed
(``tog_sim.offscreen``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def render_scene(
    out: Path,
    width: int = 960,
    height: int = 720,
    seconds: float = 4.5,
    object_name: str = "hammer",
    intent: str = "use",
) -> Path:
    """Run the scripted grasp for ``seconds`` of sim time and write a PNG of the workspace camera."""
    from .offscreen import INSTALL_HINT, default_offscreen_gl

    if default_offscreen_gl() is None:
        raise RuntimeError(f"no offscreen OpenGL for the picture: {INSTALL_HINT}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    from .constants import WORKSPACE_CAMERA
    from .env import BatchedGraspEnv, EnvConfig
    from .scripted import ScriptedGrasp

    config = EnvConfig(episode_s=max(seconds + 0.1, 1.0), object_position_noise_m=0.0, object_yaw_noise_rad=0.0)
    env = BatchedGraspEnv(config, 1, num_threads=1)
    obs = env.reset(np.array([0]), objects=[object_name], intents=[intent])
    policy = ScriptedGrasp(env)
    for _ in range(int(round(seconds * env.config.control_hz))):
        obs, *_ = env.step(policy.act(obs))
    renderer = mujoco.Renderer(env.model, height, width)
    try:
        renderer.update_scene(env.datas[0], camera=WORKSPACE_CAMERA)
        pixels = renderer.render()
    finally:
        renderer.close()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(out, pixels)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Write a PNG of the tog grasp scene.")
    parser.add_argument("--out", type=Path, default=Path("out/scene.png"))
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--seconds", type=float, default=4.5, help="sim time of the scripted grasp before the shot")
    parser.add_argument("--object", default="hammer")
    parser.add_argument("--intent", default="use")
    args = parser.parse_args(argv)
    print(render_scene(args.out, args.width, args.height, args.seconds, args.object, args.intent))


if __name__ == "__main__":
    main()
