"""The 21 hand keypoints of ContactPose (OpenPose hand order), by name.

0 is the wrist; each finger runs from its MCP (the CMC for the thumb) to the tip:
thumb 1-4, index 5-8, middle 9-12, ring 13-16, little 17-20.
"""

from __future__ import annotations

NUM_KEYPOINTS = 21
WRIST = 0
FINGER_KEYPOINTS: dict[str, tuple[int, int, int, int]] = {
    "thumb": (1, 2, 3, 4),  # CMC, MCP, IP, tip
    "index": (5, 6, 7, 8),  # MCP, PIP, DIP, tip
    "middle": (9, 10, 11, 12),
    "ring": (13, 14, 15, 16),
    "little": (17, 18, 19, 20),
}
FINGERTIPS: dict[str, int] = {finger: chain[-1] for finger, chain in FINGER_KEYPOINTS.items()}
GRASP_POINT_KEYPOINTS: tuple[int, int, int] = (4, 8, 12)
"""Thumb, index and middle fingertips: the paper's grasp point is their mean."""
PALM_KEYPOINTS: tuple[int, ...] = (0, 1, 5, 9, 13, 17)
