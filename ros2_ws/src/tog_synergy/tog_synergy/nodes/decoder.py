"""``ros2 run tog_synergy decoder``: synergy latent commands in, 16 finger joint targets out.

Subscribes ``/hand/synergy_cmd`` (tog_msgs/SynergyCommand) and publishes
``/hand/joint_targets`` (sensor_msgs/JointState, the 16 finger joints by name, positions in
rad, stamp copied from the command). The decoding is ``tog_sim.decoders.finger_targets_from_latent``
(the synergy model's ``decode_numpy``, a non-finite output replaced by the open hand, clipped
to the finger joint limits), the very step the trainer's env takes. A latent of the wrong length, outside the synergy's latent box
(``latent_low``..``latent_high``, the box the policy acts in), a wrong-length condition, or a
non-finite value is rejected with a throttled error naming the field and the limit, counted by
reason in ``~/rejections``, and takes no stamp slot: a valid command of the same stamp from
another publisher is still decoded. Only if none comes within ``reject_hold_after_s`` is the
last good target published again under that stamp (so a lockstep sim never stalls). More than
one publisher on ``/hand/synergy_cmd`` is warned about once.

A command node (``tog_ros.command_node``: rejections, fallbacks, extra-publisher warning and
``/diagnostics`` shared with the OSC) and a managed node: configure loads the artifact and refuses
a mismatch (the transition fails naming it; with autostart the process exits 1); inactive, it
answers nothing.

Parameters: ``artifact`` (a path; empty = the default artifact of ``kind`` and
``latent_dim``), ``kind`` (vae|pca), ``latent_dim``, ``expected_sha256`` (empty = no check;
on a mismatch configure is refused), read at configure.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import JointState
from tog_msgs.msg import SynergyCommand

from tog_ros.command_node import CommandNode
from tog_ros.common import RELIABLE, publish_graph_config, run_node, stamp_to_ns, subscribe
from tog_sim.constants import FINGER_JOINT_NAMES
from tog_sim.decoders import finger_targets_from_latent
from tog_sim.topics import GRAPH_CONFIG, HAND_JOINT_TARGETS, HAND_SYNERGY_CMD


def load_decoder(artifact: str, kind: str, latent_dim: int):
    """The synergy model the node decodes with (the trainer loads it the same way)."""
    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    return load_synergy(artifact or default_path(kind, latent_dim))


class SynergyDecoderNode(CommandNode):
    """Decodes latent commands into finger joint targets (see the module docstring)."""

    INACTIVE_MEANS = "decoding nothing"

    def __init__(self, **node_kwargs) -> None:
        super().__init__("synergy_decoder", HAND_SYNERGY_CMD, "tog_synergy: synergy_decoder",
                         "repeating the last good target", **node_kwargs)
        declare = self.declare_parameter
        declare("artifact", "", ParameterDescriptor(description="synergy artifact path; empty = default"))
        declare("kind", "vae", ParameterDescriptor(description="vae or pca"))
        declare("latent_dim", 2, ParameterDescriptor(description="latent dimension (1-5)"))
        declare("expected_sha256", "", ParameterDescriptor(description="refuse another artifact"))
        self.model = None  # what configure loads, and what it derives from it
        self.condition_dim = 0
        self.latent_low = self.latent_high = self.box_tolerance = self.last_good = None
        self._answered: dict[int, None] = {}  # stamps answered by a decoded command (insertion order)
        self._fallback_frames: dict[int, str] = {}
        self.publisher = self.create_publisher(JointState, HAND_JOINT_TARGETS, RELIABLE)
        subscribe(self, SynergyCommand, HAND_SYNERGY_CMD, self.on_command, RELIABLE)

    def configure(self) -> None:
        """Load the artifact the parameters name; ValueError for one that does not match them."""
        artifact, kind, latent_dim, expected = (self.get_parameter(name).value for name in (
            "artifact", "kind", "latent_dim", "expected_sha256"))
        model = load_decoder(artifact, kind, latent_dim)
        if model.latent_dim != latent_dim or model.kind != kind:
            raise ValueError(f"artifact is {model.kind} with latent dim {model.latent_dim}, "
                             f"parameters ask for {kind} with latent dim {latent_dim}")
        if expected and expected != model.sha256:
            raise ValueError(f"synergy artifact sha256 {model.sha256} differs from expected_sha256 {expected}")
        self.model = model
        self.condition_dim = int(getattr(model, "condition_dim", 0) or 0)
        self.latent_low = np.asarray(model.latent_low, dtype=float)
        self.latent_high = np.asarray(model.latent_high, dtype=float)
        # float32 wire rounding of a latent at the box's edge: a few ulps, far inside this margin
        self.box_tolerance = 1e-5 * np.maximum(self.latent_high - self.latent_low, 1.0)
        self._answered.clear()
        self._fallback_frames.clear()
        self.start_fallbacks()
        self.last_good = self.decode_latent(np.zeros(latent_dim), np.zeros(self.condition_dim))
        publish_graph_config(self, GRAPH_CONFIG, {"synergy_sha256": model.sha256, "synergy_kind": model.kind,
                                                  "latent_dim": model.latent_dim})
        self.get_logger().info(f"decoding {model.kind} latent dim {latent_dim} (sha256 {model.sha256[:12]})")

    def cleanup(self) -> None:
        self.stop_fallbacks()
        self.model = None

    def health_values(self) -> dict[str, str]:
        return {"synergy_sha256": self.model.sha256, "latent_dim": str(self.model.latent_dim)} if self.model else {}

    def validate(self, msg: SynergyCommand) -> tuple[str, str]:
        """(reason key, message naming the field and the limit) for a rejected command; ('', '') if good."""
        latent = np.asarray(msg.latent, dtype=float)
        if latent.shape != (self.model.latent_dim,):
            return "latent_wrong_length", f"latent has {latent.size} values, the synergy model takes {self.model.latent_dim}"
        if not np.all(np.isfinite(latent)):
            return "non_finite_latent", "latent holds NaN or inf"
        outside = np.flatnonzero((latent < self.latent_low - self.box_tolerance)
                                 | (latent > self.latent_high + self.box_tolerance))
        if outside.size:
            k = int(outside[0])
            return "latent_outside_box", (f"latent[{k}] = {latent[k]:.6g} is outside the synergy's latent box "
                                          f"[{self.latent_low[k]:.6g}, {self.latent_high[k]:.6g}]")
        condition = np.asarray(msg.condition, dtype=float)
        if condition.size != self.condition_dim:
            return ("condition_wrong_length",
                    f"condition has {condition.size} values, the synergy model takes {self.condition_dim}")
        if not np.all(np.isfinite(condition)):
            return "non_finite_condition", "condition holds NaN or inf"
        return "", ""

    def decode_latent(self, latent: np.ndarray, condition: np.ndarray) -> np.ndarray:
        """16 finger joint targets (rad) for one latent, by the trainer's decode step."""
        decoder = self.model if not self.condition_dim else _Conditioned(self.model, np.asarray(condition)[None])
        return finger_targets_from_latent(decoder, np.asarray(latent, dtype=float)[None])[0]

    def decode(self, msg: SynergyCommand) -> np.ndarray:
        return self.decode_latent(np.asarray(msg.latent, dtype=float), np.asarray(msg.condition, dtype=float))

    def on_command(self, msg: SynergyCommand) -> None:
        if not self.active:
            return
        stamp = stamp_to_ns(msg.header.stamp)
        key, reason = self.validate(msg)
        if key:
            self.rejections.reject(key, f"rejected synergy command (step {msg.step}): {reason}; the last good "
                                        "target holds unless a valid command of this stamp follows")
            if stamp not in self._answered:
                self.fallbacks.defer(stamp, time.monotonic())
                self._fallback_frames[stamp] = msg.header.frame_id
                while len(self._fallback_frames) > 64:
                    del self._fallback_frames[next(iter(self._fallback_frames))]
            return
        self.fallbacks.settle(stamp)
        self._fallback_frames.pop(stamp, None)
        self.last_good = self.decode(msg)
        self._publish(msg.header.stamp, msg.header.frame_id, self.last_good)
        self._answered[stamp] = None
        while len(self._answered) > 64:
            del self._answered[next(iter(self._answered))]

    def fall_back(self, stamp: int) -> None:
        """Repeat the last good target for a stamp whose command was rejected and no valid one followed."""
        from builtin_interfaces.msg import Time

        self.fallbacks.settle(stamp)
        sec, nanosec = divmod(stamp, 1_000_000_000)
        self._publish(Time(sec=sec, nanosec=nanosec), self._fallback_frames.pop(stamp, ""), self.last_good)

    def _publish(self, stamp, frame_id: str, targets: np.ndarray) -> None:
        out = JointState(name=list(FINGER_JOINT_NAMES), position=[float(x) for x in targets])
        out.header.stamp = stamp
        out.header.frame_id = frame_id
        self.counts.publish(self.publisher, out)


class _Conditioned:
    """A conditional synergy model with its condition fixed: the one-argument ``decode_numpy``
    that ``finger_targets_from_latent`` calls."""

    def __init__(self, model, condition: np.ndarray):
        self.model, self.condition = model, condition

    def decode_numpy(self, z: np.ndarray) -> np.ndarray:
        return self.model.decode_numpy(z, self.condition)


def main() -> int:
    return run_node(SynergyDecoderNode)


if __name__ == "__main__":
    sys.exit(main())
