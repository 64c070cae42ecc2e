"""Retargeted human postures per object and intent, for "distance to the nearest human grasp".

The npz holds one (N, 16) float32 array (rad, FINGER_JOINT_NAMES order) per key
``{object}__{intent}`` and ``joint_names``. It is written deterministically (fixed zip
timestamps) and read with allow_pickle=False.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from tog_sim.constants import FINGER_JOINT_NAMES

SEPARATOR = "__"


def save_retargeted_postures(postures: dict[tuple[str, str], np.ndarray], path: str | Path) -> None:
    """Write {(object, intent): (N, 16)} as an npz whose bytes depend only on the content."""
    arrays = {f"{o}{SEPARATOR}{i}": np.asarray(q, np.float32) for (o, i), q in sorted(postures.items())}
    arrays["joint_names"] = np.asarray(FINGER_JOINT_NAMES)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, array in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


def load_retargeted_postures(path: str | Path) -> dict[tuple[str, str], np.ndarray]:
    """{(object, intent): (N, 16) rad} from an npz written by save_retargeted_postures."""
    with np.load(Path(path), allow_pickle=False) as data:
        names = tuple(str(n) for n in data["joint_names"])
        if names != FINGER_JOINT_NAMES:
            raise ValueError(f"{path}: joint order {names} differs from FINGER_JOINT_NAMES")
        return {tuple(k.split(SEPARATOR)): data[k] for k in data.files if SEPARATOR in k}


def nearest_posture_distance(q: np.ndarray, human_postures: np.ndarray) -> np.ndarray:
    """L2 distance (rad, over the 16 joints) from each posture q (N, 16) to its nearest human posture (M, 16)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    h = np.asarray(human_postures, dtype=np.float64)
    d2 = (q**2).sum(1)[:, None] - 2 * q @ h.T + (h**2).sum(1)[None]
    return np.sqrt(np.maximum(d2.min(axis=1), 0.0))
