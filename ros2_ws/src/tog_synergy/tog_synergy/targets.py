"""Intent-specific grasp targets (the paper's k-means on human grasp points).

Per grasp, the grasp point is the mean of the thumb, index and middle fingertips (keypoints
4, 8, 12) in the object frame. Per object, k-means (scikit-learn, 2 clusters, fixed
random_state) splits the grasp points; each cluster is labelled by its majority intent and its
centre becomes that intent's target. Cluster sizes and label purity (the fraction of the
cluster's grasps that have its label) are reported: they describe the data, they are not a
pass/fail bound; below LOW_PURITY the object is flagged ``low_purity`` with a warning. An
object grasped with one intent only gets a warning and a single target.

``targets.json`` (read by tog_sim by path; it does not import this package)::

    {"synthetic": true, "objects": {name: {"use": [x, y, z], "handoff": [x, y, z],
      "cluster_sizes": {"use": n, "handoff": n}, "purity": {"use": p, "handoff": p}, ...}}}
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from tog_sim.constants import INTENTS

from .keypoints import GRASP_POINT_KEYPOINTS

LOW_PURITY = 0.6
"""Below this purity an object's targets are flagged ``low_purity`` and a warning is raised."""


def grasp_points(keypoints: np.ndarray) -> np.ndarray:
    """Grasp points (..., 3): the mean of keypoints 4, 8 and 12 of keypoints (..., 21, 3)."""
    return np.asarray(keypoints)[..., list(GRASP_POINT_KEYPOINTS), :].mean(axis=-2)


def compute_object_targets(points: np.ndarray, intents: list[str] | np.ndarray, object_name: str,
                           random_state: int = 0) -> dict:
    """k-means(2) targets of one object from its grasp points (N, 3) and their intents (N,)."""
    from sklearn.cluster import KMeans

    points = np.asarray(points, dtype=float)
    intents = np.asarray(intents)
    present = [i for i in INTENTS if (intents == i).any()]
    if len(points) == 0:
        raise ValueError(f"object {object_name!r} has no grasps")
    if len(present) == 1 or len(points) < 2:
        only = present[0]
        warnings.warn(f"object {object_name!r} has grasps of one intent only ({only!r}): one target", stacklevel=2)
        center = points.mean(axis=0)
        return {only: np.round(center, 6).tolist(), "cluster_sizes": {only: int(len(points))},
                "purity": {only: 1.0}, "single_intent": True, "n_grasps": int(len(points))}
    km = KMeans(n_clusters=2, n_init=10, random_state=random_state).fit(points)
    result: dict = {"cluster_sizes": {}, "purity": {}, "n_grasps": int(len(points))}
    labels_of_cluster = []
    for k in range(2):
        members = intents[km.labels_ == k]
        counts = {i: int((members == i).sum()) for i in INTENTS}
        labels_of_cluster.append(max(INTENTS, key=lambda i: (counts[i], -INTENTS.index(i))))
    if labels_of_cluster[0] == labels_of_cluster[1]:
        # Both clusters have the same majority: give each intent the cluster where its share is highest.
        share = [[float((intents[km.labels_ == k] == i).mean()) for i in INTENTS] for k in range(2)]
        first = int(np.argmax([share[0][0] - share[1][0], share[1][0] - share[0][0]]))
        labels_of_cluster = [INTENTS[0], INTENTS[1]] if first == 0 else [INTENTS[1], INTENTS[0]]
        result["majority_conflict"] = True
        warnings.warn(f"object {object_name!r}: both clusters have the same majority intent; "
                      "each intent takes the cluster where its share is highest", stacklevel=2)
    for k, label in enumerate(labels_of_cluster):
        members = intents[km.labels_ == k]
        result[label] = np.round(km.cluster_centers_[k], 6).tolist()
        result["cluster_sizes"][label] = int(len(members))
        result["purity"][label] = round(float((members == label).mean()), 4)
    if min(result["purity"].values()) < LOW_PURITY:
        result["low_purity"] = True
        warnings.warn(f"object {object_name!r}: the clusters barely separate the intents (purity "
                      f"{result['purity']}); its targets are weakly supported by the grasps", stacklevel=2)
    return result


def compute_targets(records, random_state: int = 0, objects: tuple[str, ...] | None = None,
                    synthetic: bool = True) -> dict:
    """The targets.json content from grasp records (tog_synergy.contactpose.GraspRecord)."""
    by_object: dict[str, list] = {}
    for r in records:
        if objects is None or r.object_name in objects:
            by_object.setdefault(r.object_name, []).append(r)
    out = {"synthetic": bool(synthetic), "grasp_point": "mean of keypoints 4, 8, 12 (thumb, index, middle tips)",
           "frame": "object frame of tog_sim.objects, metres", "clustering": f"k-means k=2, random_state {random_state}",
           "objects": {}}
    for name in sorted(by_object):
        recs = by_object[name]
        pts = grasp_points(np.stack([r.keypoints_m for r in recs]))
        out["objects"][name] = compute_object_targets(pts, [r.intent for r in recs], name, random_state)
    return out


def save_targets(targets: dict, path: str | Path) -> None:
    """Write targets.json (sorted keys, so equal content gives equal bytes)."""
    Path(path).write_text(json.dumps(targets, indent=1, sort_keys=True) + "\n")


def load_targets(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """object -> intent -> target (3,) in the object frame (m), from a targets.json."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read targets: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("objects"), dict):
        raise ValueError(f"{path}: expected {{'objects': {{name: {{intent: [x, y, z]}}}}}}")
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, entry in data["objects"].items():
        out[name] = {}
        for intent in INTENTS:
            if intent in entry:
                value = np.asarray(entry[intent], dtype=float)
                if value.shape != (3,):
                    raise ValueError(f"{path}: objects.{name}.{intent} must be [x, y, z], got {entry[intent]!r}")
                out[name][intent] = value
    return out
