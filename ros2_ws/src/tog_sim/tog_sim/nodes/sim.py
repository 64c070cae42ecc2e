"""``ros2 run tog_sim sim``: the MuJoCo grasp scene as a ROS 2 node.

Publishes ``/clock``, ``/joint_states`` (all 26 joints by model name: positions, velocities,
actuator efforts), ``/objects`` (the three object frames in the robot base frame),
``/episode_status``, ``/tf`` (every control step, or at ``tf_hz`` of sim time; built and published
only while someone subscribes: 33 frames cost ~1 ms of the sim's step), the latched
``/tog/graph_config`` and the latched ``/robot_description`` (URDF of the simulated robot, ``tog_sim.urdf``). Subscribes
``/arm/effort_cmd`` (efforts of the 7 arm joints, by name) and ``/hand/joint_targets``
(positions of the 16 finger joints, by name). Services: ``/sim/reset``
(tog_msgs/ResetEpisode), ``/sim/pause`` (std_srvs/SetBool), ``/sim/step`` (std_srvs/Trigger,
one control period while paused), ``/sim/stats`` (std_srvs/Trigger, JSON counters;
``mujoco_warnings`` counts MuJoCo's warnings in this process, each also logged by
``tog_sim.mujoco_log``; ``episode_sim_s`` / ``episode_wall_s`` are the sim time and this node's
wall time from the current episode's reset to its latest step, the pace it actually kept;
``episode_id`` is the current episode's, so a caller tells whether anyone reset the sim since).

The physics is ``tog_sim.env.BatchedGraspEnv`` at batch size 1: the trainer's env itself,
driven by commands instead of policy actions.

Modes (parameter ``mode``):
- ``lockstep``: every command copies the stamp of the ``/joint_states`` it answers; the sim
  advances one control period only when it holds both commands for the current stamp, and
  republishes the current state every ``republish_period_s`` while it waits.
- ``realtime``: steps against the wall clock (times ``real_time_factor``) with the latest
  commands. A missing or stale arm command falls back to a gravity-compensated hold of the
  arm's configuration (never the last torque); missing finger targets keep the last ones.
  Both are counted in ``/sim/stats``.
``-p viewer:=true`` opens MuJoCo's passive viewer on the sim (``tog_sim.viewer``: a mirror
refreshed at ``viewer_hz``, so the physics is untouched); without a display it says so in one
line and the sim runs on.
An invalid command (missing or repeated joint names, NaN, an effort beyond the Gen3 joint's
torque limit, a finger target outside its joint limits by more than ``TARGET_TOLERANCE_RAD``) is
refused with a throttled error naming the field and the limit, counted by reason in ``/sim/stats``
(``rejected``), and treated like a missing one. ``/sim/reset`` takes object names exactly as
listed, refuses one with a control character naming where it is, and echoes at most
``ECHO_CHARS`` of bad input. A ROS string ends at its first NUL on the wire (rosidl's C strings),
so ``"hammer\\0..."`` arrives here as ``"hammer"``: only a sender can refuse it (``GraspClient``
does). The node never dies on bad input.

A managed node (``tog_ros.lifecycle``): configure reads the parameters and builds the scene
(a bad value fails the transition naming it; with autostart the process exits 1), then publishes
the graph configuration, the URDF and the first state; active, it steps as its mode says;
inactive, it keeps stepping the physics on the wall clock with the arm held by gravity
compensation where it was and the fingers at their last targets, publishing the state each
period, and ignores commands (counted: ``ignored_inactive``), refusing ``/sim/reset`` and
``/sim/step``; cleanup drops the scene. Its health is on ``/diagnostics`` (``tog_sim.health``).
"""

from __future__ import annotations

from tog_sim.offscreen import INSTALL_HINT, default_offscreen_gl

default_offscreen_gl()  # before mujoco is imported: osmesa for the camera where libOSMesa is installed

import collections
import functools
import io
import json
import os
import sys
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Pose, TransformStamped, Twist
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from tog_msgs.msg import EpisodeStatus, ObjectStates
from tog_msgs.srv import ResetEpisode

from tog_ros.common import (
    LATCHED,
    RELIABLE,
    NameIndex,
    PublishCounts,
    ns_to_stamp,
    publish_graph_config,
    quat_wxyz_to_xyzw,
    run_node,
    stamp_to_ns,
    steady_timer,
    subscribe,
    warn_on_extra_publishers,
)
from tog_ros.diagnostics import DiagnosticsPublisher, Health, Window
from tog_ros.lifecycle import ManagedNode
from tog_sim import constants as C
from tog_sim import mujoco_log
from tog_sim.commands import duplicate_names
from tog_sim.config import ConfigError, load_config
from tog_sim.env import EnvConfig
from tog_sim.graph import GraphSimulation, graph_fingerprint
from tog_sim.health import sim_health
from tog_sim.nodes.params import SimParameters
from tog_sim.objects import OBJECT_NAMES
from tog_sim.topics import (
    ARM_EFFORT_CMD,
    CAMERA_IMAGE,
    CLOCK,
    EPISODE_STATUS,
    GRAPH_CONFIG,
    HAND_JOINT_TARGETS,
    JOINT_STATES,
    OBJECTS,
    ROBOT_DESCRIPTION,
    TF,
    TF_STATIC,
)
from tog_sim.urdf import IntermediateFrames, robot_urdf

BASE_FRAME = "base_link"
TARGET_TOLERANCE_RAD = 0.05
"""Finger targets may pass a joint limit by this much (a hold command copies measured positions,
which a contact can push slightly past the limit) before they are rejected."""
ECHO_CHARS = 40
"""At most this many characters of a bad request are echoed in the answer."""
LATENCY_SAMPLES = 10_000
"""Command latencies kept for /sim/stats' median and p99 (the most recent; memory stays bounded)."""
_ARM_EFFORT_LIMIT_NM = np.array([j.effort_limit_nm for j in C.ARM_JOINTS], dtype=float)
_FINGER_LOWER_RAD = np.array([j.lower_rad for j in C.FINGER_JOINTS], dtype=float)
_FINGER_UPPER_RAD = np.array([j.upper_rad for j in C.FINGER_JOINTS], dtype=float)


def _locked(method):
    """Run a callback under the node's lock (the realtime loop thread steps the sim too)."""

    @functools.wraps(method)
    def wrapper(self, *args):
        with self.lock:
            return method(self, *args)

    return wrapper


class SimNode(ManagedNode):
    """Steps the scene and speaks the graph's topics (see the module docstring)."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("sim", **node_kwargs)
        SimParameters.declare(self)
        self.lock = threading.RLock()
        self.sim: GraphSimulation | None = None  # configure builds it from the parameters
        self.mode, self.rtf, self.republish_s, self.camera_hz, self.tf_hz = "lockstep", 1.0, 0.1, 0.0, 0.0
        self.period_ns, self.step_period_s, self.tf_every = 0, 0.0, 1
        self.counts = PublishCounts(self)
        self.pub_clock = self.create_publisher(Clock, CLOCK, RELIABLE)
        self.pub_joints = self.create_publisher(JointState, JOINT_STATES, RELIABLE)
        self.pub_objects = self.create_publisher(ObjectStates, OBJECTS, RELIABLE)
        self.pub_status = self.create_publisher(EpisodeStatus, EPISODE_STATUS, RELIABLE)
        subscribe(self, JointState, ARM_EFFORT_CMD, self.on_effort, RELIABLE)
        subscribe(self, JointState, HAND_JOINT_TARGETS, self.on_targets, RELIABLE)
        self.create_service(ResetEpisode, "/sim/reset", self.on_reset)
        self.create_service(SetBool, "/sim/pause", self.on_pause)
        self.create_service(Trigger, "/sim/step", self.on_single_step)
        self.create_service(Trigger, "/sim/stats", self.on_stats)
        self.camera = None
        self.tf = self.tf_static = None
        try:  # /tf needs tf2_msgs (the real package, or the workspace's stand-in)
            from tf2_msgs.msg import TFMessage

            self.tf = (TFMessage, self.create_publisher(TFMessage, TF, RELIABLE))
            self.tf_static = self.create_publisher(TFMessage, TF_STATIC, LATCHED)
        except ImportError:
            self.get_logger().warning("tf2_msgs not found: /tf is not published")
        self.between_joints = None  # URDF links between a body's joints (IntermediateFrames)
        self._tf_msg = self._tf_transforms = None  # built once, updated in place (tf_message)
        self.pub_description = self.create_publisher(String, ROBOT_DESCRIPTION, LATCHED)
        self.viewer = None
        self.paused = False
        self.episode_counts_start: dict[str, int] = {}
        self.episode_started = False
        self._pending_answers: dict[int, list] = {}  # stamp -> [published at, arm in, fingers in]
        self._wall_start = time.monotonic()
        # (wall monotonic s, sim ns) at the current episode's reset, and at its latest step: the
        # episode's own pace, measured here rather than from where its messages are received
        self._episode_start: tuple[float, int] | None = None
        self._episode_last: tuple[float, int] | None = None
        self.arm_cmd: tuple[int, np.ndarray] | None = None  # (stamp ns, efforts)
        self.finger_cmd: tuple[int, np.ndarray] | None = None
        self.published_at = time.monotonic()
        self.stats = _fresh_stats()
        self.rejected: collections.Counter[str] = collections.Counter()  # rejected commands by reason
        self._name_index = {names: NameIndex(names) for names in (C.ARM_JOINT_NAMES, C.FINGER_JOINT_NAMES)}
        self._stop_loop = threading.Event()
        self._loop: threading.Thread | None = None
        self._republish_timer = None
        self._window = Window()
        self._rejected_window = Window()
        # /hand/joint_targets has two publishers by design (the decoder; the policy's hold after a cancel)
        warn_on_extra_publishers(self, (ARM_EFFORT_CMD,))
        self.diagnostics = DiagnosticsPublisher(self, "tog_sim: sim", self.health)

    # ---------------------------------------------------------------- lifecycle

    def configure(self) -> None:
        """Read the parameters and build the scene; ValueError naming a bad value. Publishes the
        graph configuration, the URDF and the first state, and starts the clock thread."""
        params = SimParameters.read(self)
        try:
            config = load_config(EnvConfig, params.env_config or None)
        except ConfigError as exc:
            raise ValueError(str(exc)) from exc
        with self.lock:
            self.mode, self.rtf, self.republish_s = params.mode, params.real_time_factor, params.republish_period_s
            self.camera_hz, self.tf_hz = params.camera_hz, params.tf_hz
            self.sim = GraphSimulation(config)
            self.period_ns = self.sim.control_period_ns
            self.step_period_s = self.period_ns * 1e-9 / self.rtf
            if self.camera_hz > 0:
                self.camera = self._make_camera(int(params.camera_size[0]), int(params.camera_size[1]))
            self.between_joints = IntermediateFrames(self.sim.model)
            self._tf_msg = self._tf_transforms = None
            self.tf_every = 1 if self.tf_hz <= 0 else max(1, round(1e9 / self.period_ns / self.tf_hz))
            self.pub_description.publish(String(data=robot_urdf(self.sim.model)))
            self.viewer = self._open_viewer(params.viewer_hz) if params.viewer else None
            self.paused = self.episode_started = False
            self._episode_start = self._episode_last = None
            self.arm_cmd = self.finger_cmd = None
            self.stats, self.rejected = _fresh_stats(), collections.Counter()
            # sim_instance tells a reconfigured or restarted sim from the one before it (the policy
            # ends its episode)
            publish_graph_config(self, GRAPH_CONFIG, {**graph_fingerprint(config), "mode": self.mode,
                                                      "sim_instance": f"{os.getpid()}-{time.time_ns()}"})
            if self.tf is not None:
                self.publish_static_frames()
            self.sim.reset("hammer", "use", 0)
            self.publish_state()
        if self.mode == "lockstep":
            self._republish_timer = steady_timer(self, self.republish_s, self.on_republish_timer)
        # A thread of its own sleeps to each control period's deadline (no executor timer jitter,
        # no polling): realtime steps, and the held steps of an inactive sim in either mode;
        # command callbacks and services share self.lock with it.
        self._stop_loop = threading.Event()
        self._loop = threading.Thread(target=self._clock_loop, name="sim_clock", daemon=True)
        self._loop.start()
        self.get_logger().info(f"{self.mode} at {1e9 / self.period_ns:g} Hz control, physics dt "
                               f"{config.physics.timestep_s} s x {config.substeps} substeps")

    def activate(self) -> None:
        with self.lock:
            self.sim.release_hold()

    def deactivate(self) -> None:
        """From now on the clock thread steps the physics with the arm held where it is."""
        with self.lock:
            self.sim.release_hold()

    def cleanup(self) -> None:
        self._stop_loop.set()
        if self._loop is not None:
            self._loop.join(2.0)
            self._loop = None
        if self._republish_timer is not None:
            self.destroy_timer(self._republish_timer)
            self._republish_timer = None
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
        with self.lock:
            if self.camera is not None:
                self.camera[0].close()
                self.destroy_publisher(self.camera[1])
                self.camera = None
            self.sim = None

    def health(self, window_s: float) -> Health:
        """This node's /diagnostics status (``tog_sim.health.sim_health``)."""
        with self.lock:
            totals = {k: v for k, v in self.stats.items() if k != "command_latency_ms"}
            rejected = dict(self.rejected)
            diverged = self.sim is not None and self.sim.diverged
            sim_time_s = self.sim.time_ns * 1e-9 if self.sim is not None else 0.0
        publishers = {topic: self.count_publishers(topic) for topic in (ARM_EFFORT_CMD, HAND_JOINT_TARGETS)}
        return sim_health(self.lifecycle_state, str(self.transition_error or ""), self.mode, totals,
                          self._window.delta(totals), rejected, self._rejected_window.delta(rejected), window_s,
                          publishers, diverged, sim_time_s)

    # ---------------------------------------------------------------- publishing

    def publish_state(self) -> None:
        """Publish clock, joint states, objects, status and frames of the current step."""
        self._publish_verdicts(self._publish_motion())

    def _publish_motion(self):
        """Clock, joint states and objects of the current step (what a step's physics alone fixes);
        returns their header, for ``_publish_verdicts``."""
        s = self.sim
        stamp_ns = s.time_ns
        clock = Clock()
        ns_to_stamp(stamp_ns, clock.clock)
        self.counts.publish(self.pub_clock, clock)
        joints = JointState(name=list(C.ALL_JOINT_NAMES))
        ns_to_stamp(stamp_ns, joints.header.stamp)
        joints.header.frame_id = BASE_FRAME
        q, v, e = s.joint_state()
        joints.position, joints.velocity, joints.effort = q.tolist(), v.tolist(), e.tolist()
        self.counts.publish(self.pub_joints, joints)
        objects = ObjectStates(names=list(OBJECT_NAMES))
        objects.header = joints.header
        for pos, quat, lin, ang in s.object_states():
            pose, twist = Pose(), Twist()
            pose.position.x, pose.position.y, pose.position.z = (float(x) for x in pos)
            (pose.orientation.x, pose.orientation.y, pose.orientation.z,
             pose.orientation.w) = quat_wxyz_to_xyzw(quat)
            twist.linear.x, twist.linear.y, twist.linear.z = (float(x) for x in lin)
            twist.angular.x, twist.angular.y, twist.angular.z = (float(x) for x in ang)
            objects.poses.append(pose)
            objects.twists.append(twist)
        self.counts.publish(self.pub_objects, objects)
        return joints.header

    def _publish_verdicts(self, header) -> None:
        """Status and frames of the current step (its verdicts concluded), under ``header``."""
        s = self.sim
        stamp_ns = s.time_ns
        st = s.status()
        status = EpisodeStatus(episode_id=st.episode_id, step=st.step, object_name=st.object_name,
                               intention=st.intent_index, lift_height_m=st.lift_height_m,
                               distance_to_target_m=st.distance_to_target_m,
                               distance_to_other_target_m=st.distance_to_other_target_m, lifted=st.lifted,
                               done=st.done, success=st.success)
        status.header = header
        self.counts.publish(self.pub_status, status)
        if self.tf is not None and st.step % self.tf_every == 0 and self.tf[1].get_subscription_count():
            self.counts.publish(self.tf[1], self.tf_message(header.stamp))
        if self.camera is not None and self.camera[1].get_subscription_count():
            self.publish_image(header)
        self.published_at = time.monotonic()
        self._pending_answers.setdefault(stamp_ns, [self.published_at, False, False])
        while len(self._pending_answers) > 16:
            del self._pending_answers[min(self._pending_answers)]

    def _make_camera(self, width: int, height: int):
        """(renderer, publisher, steps between frames), or None with a warning if GL is unavailable."""
        import mujoco
        from sensor_msgs.msg import CompressedImage

        try:
            renderer = mujoco.Renderer(self.sim.model, height, width)
        except Exception as exc:  # noqa: BLE001 - any GL failure means: no camera, and say why
            self.get_logger().warning(f"camera off: offscreen rendering failed ({exc}); {INSTALL_HINT}")
            return None
        every = max(1, round(1e9 / self.period_ns / self.camera_hz))
        return renderer, self.create_publisher(CompressedImage, CAMERA_IMAGE, RELIABLE), every

    def publish_image(self, header) -> None:
        """One JPEG of the workspace camera (every ``camera_hz`` of sim time)."""
        from PIL import Image
        from sensor_msgs.msg import CompressedImage

        renderer, publisher, every = self.camera
        if self.sim.status().step % every:
            return
        renderer.update_scene(self.sim.data, camera=C.WORKSPACE_CAMERA)
        buffer = io.BytesIO()
        Image.fromarray(renderer.render()).save(buffer, format="JPEG", quality=80)
        msg = CompressedImage(format="jpeg", data=buffer.getvalue())
        msg.header.stamp = header.stamp
        msg.header.frame_id = C.WORKSPACE_CAMERA
        self.counts.publish(publisher, msg)

    def publish_static_frames(self) -> None:
        """/tf_static: world -> base_link (identity: the robot base is the world origin) and the table."""
        msg = self.tf[0]()
        for parent, child, pos in (("world", BASE_FRAME, (0.0, 0.0, 0.0)),
                                   (BASE_FRAME, "table", self.sim.table_position())):
            t = TransformStamped()
            t.header.frame_id, t.child_frame_id = parent, child
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in pos)
            t.transform.rotation.w = 1.0
            msg.transforms.append(t)
        self.counts.publish(self.tf_static, msg)

    def tf_message(self, stamp):
        """tf2_msgs/TFMessage: every body, the palm frame and the objects as children of base_link.

        One message, built on the first call (a TransformStamped per frame, names fixed) and
        updated in place after: constructing ~33 TransformStamped per step was ~half of the sim's
        publishing time (py-spy profile of the sim node). Publishing copies it, so the reuse is safe."""
        frames = self.sim.frames() + self.between_joints.frames(self.sim.data)
        if self._tf_msg is None:
            self._tf_msg = self.tf[0]()
            for name, _pos, _quat in frames:
                t = TransformStamped()
                t.header.frame_id = BASE_FRAME
                t.child_frame_id = name
                self._tf_msg.transforms.append(t)
            self._tf_transforms = [(t.header, t.transform.translation, t.transform.rotation)
                                   for t in self._tf_msg.transforms]
        for (header, translation, rotation), (_name, pos, quat) in zip(self._tf_transforms, frames):
            header.stamp = stamp
            translation.x, translation.y, translation.z = float(pos[0]), float(pos[1]), float(pos[2])
            rotation.w, rotation.x, rotation.y, rotation.z = (float(quat[0]), float(quat[1]), float(quat[2]),
                                                              float(quat[3]))
        return self._tf_msg

    # ---------------------------------------------------------------- commands

    def _parse(self, msg: JointState, names: tuple[str, ...], field: str) -> np.ndarray | None:
        values = getattr(msg, field)
        index, missing = self._name_index[names].lookup(msg.name)
        twice = duplicate_names(tuple(msg.name)) if index is not None else ()
        if twice:
            key = "duplicate_joints"
            reason = (f"joint {twice[0]} named {list(msg.name).count(twice[0])} times"
                      f"{f' (and {len(twice) - 1} more joints)' if len(twice) > 1 else ''}: name each joint once")
        elif missing:
            key = "missing_joints"
            reason = (f"missing joints {', '.join(missing[:3])}{'...' if len(missing) > 3 else ''} "
                      f"(use joint names {names[0]}..)")
        elif len(values) != len(msg.name):
            key, reason = "length_mismatch", f"{len(msg.name)} names but {len(values)} {field} values"
        else:
            out = np.asarray(values, dtype=float)[index]
            key, reason = _range_rejection(names, field, out)
            if not key:
                return out
        self.stats["rejected_commands"] += 1
        self.rejected[key] += 1
        if field == "effort":  # two call sites: each has its own throttle
            self.get_logger().error(f"rejected arm command: {reason}", throttle_duration_sec=1.0)
        else:
            self.get_logger().error(f"rejected hand command: {reason}", throttle_duration_sec=1.0)
        return None

    @_locked
    def on_effort(self, msg: JointState) -> None:
        if not self.active:  # inactive: the arm is held, commands are not even checked
            self.stats["ignored_inactive"] += 1
            return
        efforts = self._parse(msg, C.ARM_JOINT_NAMES, "effort")
        if efforts is not None:
            self.arm_cmd = (stamp_to_ns(msg.header.stamp), efforts)
            self._note_answer(self.arm_cmd[0], 1)
            self._maybe_step()

    @_locked
    def on_targets(self, msg: JointState) -> None:
        if not self.active:
            self.stats["ignored_inactive"] += 1
            return
        targets = self._parse(msg, C.FINGER_JOINT_NAMES, "position")
        if targets is not None:
            self.finger_cmd = (stamp_to_ns(msg.header.stamp), targets)
            self._note_answer(self.finger_cmd[0], 2)
            self._maybe_step()

    def _note_answer(self, stamp: int, which: int) -> None:
        """Latency from a state's (first) publication to the receipt of both commands answering it."""
        entry = self._pending_answers.get(stamp)
        if entry is None or (entry[1] and entry[2]):
            return
        entry[which] = True
        if entry[1] and entry[2]:
            self.stats["command_latency_ms"].append((time.monotonic() - entry[0]) * 1e3)

    def _maybe_step(self) -> None:
        """Lockstep: advance once both commands answer the current stamp."""
        now = self.sim.time_ns
        if not (self.arm_cmd and self.finger_cmd and self.arm_cmd[0] == now and self.finger_cmd[0] == now):
            return
        if self.mode == "lockstep" and not self.paused and not self.sim.done:
            self.advance(self.arm_cmd[1], self.finger_cmd[1])

    def advance(self, efforts: np.ndarray | None, targets: np.ndarray | None) -> None:
        """One control period with these commands (None: hold), then publish the new state."""
        if efforts is None:
            self.stats["held_arm"] += 1
            efforts = self.sim.hold_torques()
        else:
            self.sim.release_hold()
        if targets is None:
            self.stats["held_fingers"] += 1
            targets = self.sim.finger_targets
        # The physics, then the new joint and object states out at once: the policy (and the OSC's
        # state terms) work on them while the verdicts are concluded and the status follows.
        self.sim.advance(efforts, targets)
        try:
            header = self._publish_motion()
        finally:
            self.sim.conclude()
        self.stats["steps"] += 1
        if self._episode_start is not None:
            self._episode_last = (time.monotonic(), self.sim.time_ns)
        if self.sim.diverged:
            self.stats["diverged_episodes"] += 1
            self.get_logger().error("the physics diverged: episode ended and flagged (reset to continue)")
        self._publish_verdicts(header)

    # ---------------------------------------------------------------- timers

    @_locked
    def on_republish_timer(self) -> None:
        # Only within an episode someone started: the idle state after start-up stays quiet, so
        # a bag opened before a reset holds nothing of the previous episode.
        if (self.active and self.episode_started and not self.sim.done
                and time.monotonic() - self.published_at >= self.republish_s):
            self.stats["republished"] += 1
            self.publish_state()

    def _clock_loop(self) -> None:
        """At each control period's deadline (wall clock over ``real_time_factor``): inactive, a held
        step (``_held_step``); active in realtime mode, a step with the commands that answer the
        current state if both arrived in time (else: hold the arm, counted as missed); active in
        lockstep mode, nothing (the commands step the sim)."""
        next_step_at = time.monotonic() + self.step_period_s
        while not self._stop_loop.is_set():
            delay = next_step_at - time.monotonic()
            if delay > 0 and self._stop_loop.wait(delay):
                return
            if self.active and self.mode == "lockstep":  # the commands step it: not even the lock
                next_step_at = time.monotonic() + self.step_period_s
                continue
            with self.lock:
                if not rclpy.ok() or self.sim is None:
                    return
                if self.paused:
                    pass
                elif not self.active:
                    self._held_step()
                elif self.mode == "realtime" and not self.sim.done:
                    now = self.sim.time_ns
                    fresh_arm = self.arm_cmd is not None and self.arm_cmd[0] == now
                    fresh_fingers = self.finger_cmd is not None and self.finger_cmd[0] == now
                    if not (fresh_arm and fresh_fingers) and self.episode_started:
                        self.stats["missed_periods"] += 1
                    self.advance(self.arm_cmd[1] if fresh_arm else None,
                                 self.finger_cmd[1] if self.finger_cmd is not None else None)
            next_step_at += self.step_period_s
            if time.monotonic() - next_step_at > 2 * self.step_period_s:  # far behind: no burst to catch up
                self.stats["overruns"] += 1
                next_step_at = time.monotonic() + self.step_period_s

    def _held_step(self) -> None:
        """Inactive: one control period of physics with the arm held where it was at deactivation
        (gravity and the measured external torques compensated: ``GraphSimulation.hold_period``) and
        the fingers at their last targets, outside the episode (no episode step); the state goes out
        as after any step."""
        self.sim.hold_period()
        self.stats["inactive_steps"] += 1
        self.publish_state()

    def _open_viewer(self, rate_hz: float):
        """tog_sim.viewer.SimViewer on the sim, or None with one line saying why (the sim runs on)."""
        from tog_sim.viewer import SimViewer

        try:
            viewer = SimViewer(self.sim.model, self.sim.data, self.lock, rate_hz)
        except (RuntimeError, ValueError) as exc:
            self.get_logger().warning(f"viewer off: {exc}")
            return None
        self.get_logger().info(f"viewer open at {rate_hz:g} Hz")
        return viewer

    # ---------------------------------------------------------------- services

    @_locked
    def on_reset(self, request, response):
        if not self.active:
            response.success, response.message = False, self._not_active()
            return response
        name = request.object_name
        if name not in OBJECT_NAMES:  # exact names only; a bad one is echoed short and printable
            shown = repr(name[:ECHO_CHARS]) + (f" (+{len(name) - ECHO_CHARS} characters)" if len(name) > ECHO_CHARS
                                               else "")
            control = next((k for k, ch in enumerate(name) if ord(ch) < 32 or ord(ch) == 127), None)
            why = f" (a control character at index {control})" if control is not None else ""
            response.success = False
            response.message = f"unknown object {shown}{why}; valid objects: {', '.join(OBJECT_NAMES)}"
            return response
        try:
            intent = C.INTENTS[request.intention]
        except IndexError:
            response.success = False
            response.message = f"unknown intention {request.intention}; valid: 0 (use), 1 (handoff)"
            return response
        try:
            pos, quat = self.sim.reset(request.object_name, intent, int(request.seed))
        except ValueError as exc:
            response.success, response.message = False, str(exc)
            return response
        self.arm_cmd = self.finger_cmd = None
        self.episode_counts_start = dict(self.counts.counts)
        self.episode_started = True
        self._episode_start = self._episode_last = (time.monotonic(), self.sim.time_ns)
        response.success = True
        response.episode_id = int(self.sim.episode_id)
        response.message = f"episode {self.sim.episode_id}: {request.object_name}, {intent}, seed {request.seed}"
        p = response.initial_object_pose
        p.position.x, p.position.y, p.position.z = (float(x) for x in pos)
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quat_wxyz_to_xyzw(quat)
        ns_to_stamp(self.sim.time_ns, response.start_stamp)
        self.publish_state()
        return response

    @_locked
    def on_pause(self, request, response):
        if self.sim is None:
            response.success, response.message = False, self._not_active()
            return response
        self.paused = bool(request.data)
        response.success, response.message = True, "paused" if self.paused else "running"
        return response

    @_locked
    def on_single_step(self, _request, response):
        if not self.active:
            response.success, response.message = False, self._not_active()
        elif not self.paused:
            response.success, response.message = False, "single-step needs the sim paused (/sim/pause true)"
        elif self.sim.done:
            response.success, response.message = False, "the episode is over; reset first"
        else:
            now = self.sim.time_ns
            arm = self.arm_cmd[1] if self.arm_cmd and self.arm_cmd[0] == now else None
            fingers = self.finger_cmd[1] if self.finger_cmd else None
            self.advance(arm, fingers)
            response.success, response.message = True, f"stepped to t = {self.sim.time_ns * 1e-9:.3f} s"
        return response

    def _not_active(self) -> str:
        return (f"the sim is {self.lifecycle_state}: bring it to active first (its lifecycle: "
                "/sim/change_state configure, then activate)")

    @_locked
    def on_stats(self, _request, response):
        if self.sim is None:
            response.success, response.message = False, self._not_active()
            return response
        lat = np.array(self.stats["command_latency_ms"]) if self.stats["command_latency_ms"] else np.zeros(1)
        out = {k: v for k, v in self.stats.items() if k != "command_latency_ms"}
        out.update(episode_id=int(self.sim.episode_id), latency_ms_median=float(np.median(lat)), latency_ms_p99=float(np.percentile(lat, 99)),
                   latency_samples=len(self.stats["command_latency_ms"]), rejected=dict(self.rejected),
                   sim_time_s=self.sim.time_ns * 1e-9, lifecycle_state=self.lifecycle_state, mujoco_warnings=mujoco_log.warning_count(),
                   wall_time_s=time.monotonic() - self._wall_start,
                   episode_sim_s=(self._episode_last[1] - self._episode_start[1]) * 1e-9 if self._episode_start else 0.0,
                   episode_wall_s=self._episode_last[0] - self._episode_start[0] if self._episode_start else 0.0,
                   publish_counts=dict(self.counts.counts),
                   episode_publish_counts={t: n - self.episode_counts_start.get(t, 0)
                                           for t, n in self.counts.counts.items()})
        response.success, response.message = True, json.dumps(out)
        return response


def _fresh_stats() -> dict:
    """The counters of /sim/stats, zero (a configure starts them again)."""
    return {"steps": 0, "held_arm": 0, "held_fingers": 0, "rejected_commands": 0, "republished": 0,
            "command_latency_ms": collections.deque(maxlen=LATENCY_SAMPLES), "missed_periods": 0, "overruns": 0,
            "inactive_steps": 0, "ignored_inactive": 0, "diverged_episodes": 0}


def _range_rejection(names: tuple[str, ...], field: str, values: np.ndarray) -> tuple[str, str]:
    """(reason key, message naming the joint, the value and the limit), or ('', '') for a good command."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        return f"non_finite_{field}", f"non-finite {field} for {names[bad[0]]}"
    if field == "effort":
        over = np.flatnonzero(np.abs(values) > _ARM_EFFORT_LIMIT_NM)
        if over.size:
            k = int(over[0])
            return "effort_over_limit", (f"effort {values[k]:.6g} N m for {names[k]} exceeds its torque limit "
                                         f"{_ARM_EFFORT_LIMIT_NM[k]:g} N m")
    else:
        out = np.flatnonzero((values < _FINGER_LOWER_RAD - TARGET_TOLERANCE_RAD)
                             | (values > _FINGER_UPPER_RAD + TARGET_TOLERANCE_RAD))
        if out.size:
            k = int(out[0])
            return "target_out_of_range", (f"position target {values[k]:.6g} rad for {names[k]} is outside its "
                                           f"joint limits [{_FINGER_LOWER_RAD[k]:g}, {_FINGER_UPPER_RAD[k]:g}] rad")
    return "", ""


def main() -> int:
    return run_node(SimNode)


if __name__ == "__main__":
    sys.exit(main())
