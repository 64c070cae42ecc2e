"""Write a PNG of the simulation scene (``make render``): see tog_sim.render."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "tog_sim"))

from tog_sim.render import main  # noqa: E402

if __name__ == "__main__":
    main()
