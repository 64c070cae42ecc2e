"""``ros2 run tog_sim osc``: end-effector twists in, arm joint torques out.

Subscribes ``/arm/twist_cmd`` (geometry_msgs/TwistStamped: the palm frame's velocity in m/s
and rad/s in the robot base frame, i.e. the policy's displacement for one control period
divided by that period) and ``/joint_states``; publishes ``/arm/effort_cmd``
(sensor_msgs/JointState, the 7 arm joints by name, efforts in N m) stamped with the stamp
of the joint state it answers. The torques come from ``tog_sim.osc``, the same controller
the trainer's env runs, on this node's own copy of the model set to the received joint state.

A NaN, inf or over-limit twist (faster than ``twist_limit_factor`` times the fastest the
policy's action scaling can command) is rejected (throttled error naming the limit, counted by
reason in ``~/rejections``) and takes no stamp slot: a valid twist of the same stamp from
another publisher is still executed. Only if none comes within ``reject_hold_after_s`` does the
arm hold its pose for that stamp (the OSC runs with a zero displacement), so a lockstep sim is
never left waiting. More than one publisher on ``/arm/twist_cmd`` is warned about once. Gains
are ROS parameters generated from ``OSCConfig`` and validated by it on every change.

A command node (``tog_ros.command_node``: rejections, fallbacks, extra-publisher warning and
``/diagnostics`` shared with the synergy decoder) and a managed node: configure loads the env
config and the model and refuses a bad one (the transition fails naming it; with autostart the
process exits 1); inactive, it answers nothing.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict

import mujoco
import numpy as np
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import JointState

from tog_ros.command_node import CommandNode
from tog_ros.common import RELIABLE, publish_graph_config, run_node, stamp_to_ns, subscribe
from tog_ros.stamps import StampJoin
from tog_sim import commands
from tog_sim.config import ConfigError, load_config
from tog_sim.constants import ARM_JOINT_NAMES
from tog_sim.env_config import EnvConfig
from tog_sim.nodes.params import ConfigParameters
from tog_sim.osc import OperationalSpaceController, OSCConfig, OSCStateTerms, forward_for_osc
from tog_sim.scene import build_model
from tog_sim.topics import ARM_EFFORT_CMD, ARM_TWIST_CMD, GRAPH_CONFIG, JOINT_STATES

_PENDING = 8  # joint states / twists kept while waiting for their partner


class OSCNode(CommandNode):
    """Turns arm twists into joint torques (see the module docstring)."""

    INACTIVE_MEANS = "answering no twist"

    def __init__(self, **node_kwargs) -> None:
        super().__init__("osc", ARM_TWIST_CMD, "tog_sim: osc", "holding the arm", **node_kwargs)
        self.declare_parameter(
            "env_config", "", ParameterDescriptor(description="EnvConfig YAML of the graph; empty = defaults"))
        self.declare_parameter("twist_limit_factor", 1.5, ParameterDescriptor(
            description="reject twists faster than this times the largest one the policy's action scaling "
                        "can command (sqrt(3) * scale * control_hz)"))
        self.gains: ConfigParameters | None = None  # declared at the first configure (defaults from the env)
        self.controller = None  # what configure builds, and what it derives from the env
        self.control_hz = self.control_period_s = self.max_linear = self.max_angular = 0.0
        self.model = self.data = None
        self.joint_qpos: dict[str, int] = {}
        self.joint_dof: dict[str, int] = {}
        self._layouts: dict[tuple, tuple] = {}  # joint-name list -> _state_layout
        # stamp -> (the joint state, its OSC terms), computed on arrival: while the policy works on
        # the same state, so a twist that follows costs only the command's part of the law
        self._terms: dict[int, tuple[JointState, OSCStateTerms]] = {}
        self.join = StampJoin((JOINT_STATES, ARM_TWIST_CMD), keep=_PENDING)  # a state and its twist share a stamp
        self.publisher = self.create_publisher(JointState, ARM_EFFORT_CMD, RELIABLE)
        subscribe(self, JointState, JOINT_STATES, self.on_joint_state, RELIABLE)
        subscribe(self, TwistStamped, ARM_TWIST_CMD, self.on_twist, RELIABLE)

    def configure(self) -> None:
        """Load the env config and build the model and controller; ValueError naming a bad value."""
        config_path = self.get_parameter("env_config").value
        try:
            env = load_config(EnvConfig, config_path or None)
        except ConfigError as exc:
            raise ValueError(str(exc)) from exc
        self.control_hz = env.control_hz
        self.control_period_s = 1.0 / env.control_hz
        factor = float(self.get_parameter("twist_limit_factor").value)
        if not (factor > 0.0 and math.isfinite(factor)):
            raise ValueError(f"twist_limit_factor must be a finite factor > 0, got {factor!r}")
        self.max_linear = factor * math.sqrt(3) * env.action_position_scale_m * env.control_hz
        self.max_angular = factor * math.sqrt(3) * env.action_rotation_scale_rad * env.control_hz
        self.model = build_model(env.physics)
        self.data = mujoco.MjData(self.model)
        if self.gains is None:  # gains.* live on across configurations (set them while unconfigured too)
            self.gains = ConfigParameters(self, OSCConfig, "gains.", initial=env.osc, on_change=self._set_gains)
        self.joint_qpos = {n: self.model.jnt_qposadr[self.model.joint(n).id] for n in _robot_joints(self.model)}
        self.joint_dof = {n: self.model.jnt_dofadr[self.model.joint(n).id] for n in _robot_joints(self.model)}
        self._layouts.clear()
        self._terms.clear()
        self.join = StampJoin((JOINT_STATES, ARM_TWIST_CMD), keep=_PENDING)
        self.controller = OperationalSpaceController(self.model, self.gains.config)
        self.start_fallbacks()
        self._publish_config()

    def cleanup(self) -> None:
        self.stop_fallbacks()
        self.controller = None

    def _set_gains(self, config: OSCConfig) -> None:
        if self.controller is None:  # unconfigured: the next configure builds it with these gains
            return
        self.controller = OperationalSpaceController(self.model, config)
        self._terms.clear()  # computed with the old gains
        self._publish_config()

    def _publish_config(self) -> None:
        fields = {f"osc.{k}": v for k, v in asdict(self.gains.config).items()}
        fields["control_hz"] = self.control_hz
        publish_graph_config(self, GRAPH_CONFIG, fields)

    def on_joint_state(self, msg: JointState) -> None:
        if not self.active:
            return
        stamp = self.join.add(JOINT_STATES, msg)
        if self.join.complete(stamp) is not None:  # its twist came first
            self._answer_when_joined(stamp)
            return
        terms = self._state_terms(msg)  # the twist is still to come: the state's part now
        if terms is not None:
            self._terms[stamp] = (msg, terms)
            while len(self._terms) > _PENDING:
                del self._terms[next(iter(self._terms))]

    def on_twist(self, msg: TwistStamped) -> None:
        if not self.active:
            return
        twist = commands.twist_array(msg.twist)
        reason = commands.twist_rejection(twist, self.max_linear, self.max_angular)
        if reason:
            self.rejections.reject("non_finite_twist" if not np.all(np.isfinite(twist)) else "twist_over_limit",
                                   f"rejected twist: {reason}; the arm holds unless a valid twist of this stamp follows")
            self.fallbacks.defer(stamp_to_ns(msg.header.stamp), time.monotonic())
            return
        self._answer_when_joined(self.join.add(ARM_TWIST_CMD, msg))

    def _answer_when_joined(self, stamp: int) -> None:
        pair = self.join.complete(stamp)
        if pair is not None:
            self.join.pop(stamp)
            self.fallbacks.settle(stamp)
            twist = commands.twist_array(pair[ARM_TWIST_CMD].twist)
            self.answer(pair[JOINT_STATES], commands.twist_to_displacement(twist, self.control_period_s))

    def fall_back(self, stamp: int) -> None:
        """Hold the arm for a stamp whose twist was rejected and no valid one followed."""
        state = self.join.get(JOINT_STATES, stamp)
        if state is not None:  # else keep waiting for the state (until the entry expires)
            self.join.pop(stamp)
            self.fallbacks.settle(stamp)
            self.answer(state, np.zeros(6))

    def _state_layout(self, names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions in ``names`` of this model's robot joints, their qpos and dof addresses),
        cached per name list (the sim sends the same one every step); unknown names are skipped."""
        key = tuple(names)
        layout = self._layouts.get(key)
        if layout is None:
            src = [k for k, n in enumerate(key) if n in self.joint_qpos]
            layout = (np.array(src, dtype=np.intp), np.array([self.joint_qpos[key[k]] for k in src], dtype=np.intp),
                      np.array([self.joint_dof[key[k]] for k in src], dtype=np.intp))
            if len(self._layouts) >= 8:
                self._layouts.clear()
            self._layouts[key] = layout
        return layout

    def _state_terms(self, state: JointState) -> OSCStateTerms | None:
        """The OSC law's terms of ``state`` (None, logged, for a malformed one)."""
        if not len(state.name) == len(state.position) == len(state.velocity):
            self.get_logger().error("malformed /joint_states (names, positions, velocities differ in length)",
                                    throttle_duration_sec=1.0)
            return None
        src, qpos_adr, dof_adr = self._state_layout(state.name)
        self.data.qpos[qpos_adr] = np.asarray(state.position, dtype=float)[src]
        self.data.qvel[dof_adr] = np.asarray(state.velocity, dtype=float)[src]
        forward_for_osc(self.model, self.data)  # what the controller reads, not a whole mj_forward
        return self.controller.state_terms_for_data(self.data)

    def answer(self, state: JointState, displacement: np.ndarray) -> None:
        """Torques for ``displacement`` (one control period; zeros: hold) from ``state``, stamped like it."""
        cached = self._terms.pop(stamp_to_ns(state.header.stamp), None)
        # the terms of this very message (a restarted sim may send another state under a stamp seen before)
        terms = cached[1] if cached is not None and cached[0] is state else self._state_terms(state)
        if terms is None:
            return
        torques = self.controller.torques_for_terms(terms, displacement)
        out = JointState(name=list(ARM_JOINT_NAMES), effort=torques.tolist())
        out.header.stamp = state.header.stamp
        out.header.frame_id = state.header.frame_id
        self.counts.publish(self.publisher, out)


def _robot_joints(model: mujoco.MjModel) -> list[str]:
    """Hinge joints of the robot (everything but the objects' free joints)."""
    return [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]


def main() -> int:
    return run_node(OSCNode)


if __name__ == "__main__":
    sys.exit(main())
