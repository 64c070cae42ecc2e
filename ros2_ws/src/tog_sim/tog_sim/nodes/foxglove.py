"""``ros2 run tog_sim foxglove``: the graph live in the Foxglove app, over a Foxglove WebSocket server.

Connect the app to ``ws://localhost:8765`` ("Open connection", Foxglove WebSocket). The server
(the ``foxglove-sdk`` package) binds ``127.0.0.1`` unless ``-p host:=...`` says otherwise, and
serves, as foxglove_bridge does, each graph topic as a channel of its own: the messages' CDR
bytes unchanged (raw subscriptions, nothing deserialized here) under their ``ros2msg`` schema,
so the app decodes them itself: ``/joint_states``, ``/objects``, ``/episode_status``, ``/tf``,
``/tf_static``, ``/robot_description`` (the app's URDF layer renders the robot from it and
``/tf``), ``/tog/graph_config``, ``/intention``, ``/clock`` and the camera's JPEG frames
(when the sim's ``camera_hz`` is on). Parameter ``topics`` narrows or extends the list
(any topic of ``tog_sim.topics.TOPIC_TYPES``).

Besides: ``/tog/scene``, a ``foxglove.SceneUpdate`` built once from the MJCF's geoms (the
robot, the table and the three objects as boxes, cylinders and spheres, one entity per body,
each locked to its body's ``/tf`` frame), so the 3D panel shows the scene moving with no URDF
at all. Latched topics and the scene are sent again to every new subscriber (and each
``resend_period_s``), so a client that connects late sees them too. The server's time follows
``/clock`` (sim time), and messages are logged at that time.
"""

from __future__ import annotations

import importlib
import ipaddress
import sys
import threading

import mujoco
import numpy as np
from foxglove.websocket import ServerListener
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from tog_ros.common import LATCHED, RELIABLE, run_node, stamp_to_ns, steady_timer
from tog_sim.topics import (
    CAMERA_IMAGE,
    CLOCK,
    EPISODE_STATUS,
    GRAPH_CONFIG,
    INTENTION,
    JOINT_STATES,
    OBJECTS,
    ROBOT_DESCRIPTION,
    TF,
    TF_STATIC,
    TOPIC_TYPES,
)

SCENE_TOPIC = "/tog/scene"
DEFAULT_TOPICS = (JOINT_STATES, OBJECTS, EPISODE_STATUS, TF, TF_STATIC, ROBOT_DESCRIPTION, GRAPH_CONFIG, INTENTION,
                  CLOCK, CAMERA_IMAGE)
LATCHED_TOPICS = (TF_STATIC, ROBOT_DESCRIPTION, GRAPH_CONFIG, INTENTION)
"""Published transient-local in the graph: kept here and resent to late subscribers."""
_LATCHED_KEEP = 16  # /tog/graph_config has one message per node


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _rgba(model: mujoco.MjModel, geom: int):
    from foxglove.messages import Color

    mat = model.geom_matid[geom]
    r, g, b, a = (model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom]).tolist()
    return Color(r=r, g=g, b=b, a=a)


def _pose(pos, quat):
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(position=Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                orientation=Quaternion(x=float(quat[1]), y=float(quat[2]), z=float(quat[3]), w=float(quat[0])))


def scene_entities(model: mujoco.MjModel, timestamp_ns: int = 0) -> list:
    """foxglove.SceneEntity per body with geoms (floor excluded): primitives posed in the body frame,
    ``frame_id`` the body's ``/tf`` frame, frame-locked. A capsule is a cylinder and two spheres."""
    from foxglove.messages import (
        CubePrimitive,
        CylinderPrimitive,
        SceneEntity,
        SpherePrimitive,
        Timestamp,
        Vector3,
    )

    stamp = Timestamp(sec=timestamp_ns // 1_000_000_000, nsec=timestamp_ns % 1_000_000_000)
    by_body: dict[int, dict[str, list]] = {}
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body == 0:  # the world body: the floor plane (the app draws its own grid)
            continue
        kind, size = int(model.geom_type[g]), model.geom_size[g]
        pos, quat, color = model.geom_pos[g], model.geom_quat[g], _rgba(model, g)
        prims = by_body.setdefault(body, {"cubes": [], "spheres": [], "cylinders": []})
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            prims["cubes"].append(CubePrimitive(pose=_pose(pos, quat), size=Vector3(
                x=2 * float(size[0]), y=2 * float(size[1]), z=2 * float(size[2])), color=color))
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            d = 2 * float(size[0])
            prims["spheres"].append(SpherePrimitive(pose=_pose(pos, quat), size=Vector3(x=d, y=d, z=d), color=color))
        elif kind in (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_CAPSULE)):
            d, length = 2 * float(size[0]), 2 * float(size[1])
            prims["cylinders"].append(CylinderPrimitive(pose=_pose(pos, quat), size=Vector3(x=d, y=d, z=length),
                                                        bottom_scale=1.0, top_scale=1.0, color=color))
            if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                axis = np.zeros(3)
                mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, size[1]]), quat)
                for end in (pos + axis, pos - axis):
                    prims["spheres"].append(SpherePrimitive(pose=_pose(end, quat), size=Vector3(x=d, y=d, z=d),
                                                            color=color))
        else:
            raise ValueError(f"geom {model.geom(g).name!r}: type {kind} has no Foxglove primitive")
    return [SceneEntity(timestamp=stamp, frame_id=model.body(b).name, id=model.body(b).name, frame_locked=True,
                        **prims) for b, prims in sorted(by_body.items())]


class _Subscriptions(ServerListener):
    """foxglove ServerListener: notes which channels got a new subscriber (served from a timer).

    It derives from the SDK's ``ServerListener``, so every hook the server calls (``on_unsubscribe``
    at each client's disconnect, once per channel it had subscribed, and the client-publishing
    hooks) exists and does nothing unless overridden here."""

    def __init__(self):
        self.lock = threading.Lock()
        self.pending: set[int] = set()

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.pending.add(channel.id)

    def on_unsubscribe(self, client, channel) -> None:
        """Nothing to undo: a channel's next subscriber is noted by ``on_subscribe`` again."""

    def take(self) -> set[int]:
        with self.lock:
            out, self.pending = self.pending, set()
        return out


class FoxgloveNode(Node):
    """Serves the graph's topics and the scene to Foxglove clients (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("foxglove")
        import foxglove
        from foxglove import Channel, Schema
        from foxglove.channels import SceneUpdateChannel
        from foxglove.websocket import Capability

        from tog_sim.bags import tog_typestore
        from tog_sim.scene import build_model

        p = self.declare_parameter
        host = p("host", "127.0.0.1", ParameterDescriptor(
            description="address to bind; anything but loopback exposes the graph to the network")).value
        port = int(p("port", 8765, ParameterDescriptor(description="TCP port (0 = any free port)")).value)
        topics = list(p("topics", list(DEFAULT_TOPICS), ParameterDescriptor(
            description="graph topics to serve (names from tog_sim.topics)")).value)
        self.resend_period_s = float(p("resend_period_s", 1.0, ParameterDescriptor(
            description="resend the scene and the latched topics this often (s)", dynamic_typing=True)).value)
        unknown = [t for t in topics if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f"unknown topics {', '.join(unknown)}; valid: {', '.join(TOPIC_TYPES)}")
        if not 0 <= port <= 65535:
            raise ValueError(f"port must be in 0..65535, got {port}")
        if not self.resend_period_s > 0:
            raise ValueError(f"resend_period_s must be > 0, got {self.resend_period_s}")
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = host == "localhost"
        store = tog_typestore()
        self.lock = threading.Lock()
        self.clock_ns = 0
        self.channels: dict[str, Channel] = {}
        self.latched: dict[str, list[bytes]] = {t: [] for t in topics if t in LATCHED_TOPICS}
        for topic in topics:
            type_name = TOPIC_TYPES[topic]
            definition, _md5 = store.generate_msgdef(type_name, ros_version=2)
            self.channels[topic] = Channel(topic, schema=Schema(name=type_name, encoding="ros2msg",
                                                                data=definition.encode()), message_encoding="cdr")
            self.create_subscription(message_class(type_name), topic, lambda data, t=topic: self.on_raw(t, data),
                                     LATCHED if topic in LATCHED_TOPICS else RELIABLE, raw=True)
        if CLOCK not in topics:
            self.create_subscription(Clock, CLOCK, self.on_clock, RELIABLE)
        self.model = build_model()
        self.scene = SceneUpdateChannel(SCENE_TOPIC)
        self.new_subscribers = _Subscriptions()
        try:
            self.server = foxglove.start_server(name="tog", host=host, port=port, capabilities=[Capability.Time],
                                                server_listener=self.new_subscribers)
        except (RuntimeError, OSError) as exc:
            raise ValueError(f"cannot serve on {host}:{port} ({exc}): choose another -p port:=...") from exc
        self.port = self.server.port
        steady_timer(self, 0.1, self.on_new_subscribers)
        steady_timer(self, self.resend_period_s, self.resend)
        where = f"ws://{host}:{self.port}"
        if not loopback:
            self.get_logger().warning(f"serving on {host}: anyone who can reach port {self.port} sees the graph")
        self.get_logger().info(f"Foxglove WebSocket server on {where}: {len(topics)} topics and {SCENE_TOPIC}")

    # ---------------------------------------------------------------- graph -> clients

    def on_raw(self, topic: str, data: bytes) -> None:
        if topic == CLOCK and len(data) >= 12 and data[1] == 1:  # little-endian CDR: int32 sec, uint32 nanosec
            self._set_clock(int.from_bytes(data[4:8], "little", signed=True) * 1_000_000_000
                            + int.from_bytes(data[8:12], "little"))
        if topic in self.latched:
            with self.lock:
                kept = self.latched[topic]
                kept.append(data)
                del kept[:-_LATCHED_KEEP]
        self.channels[topic].log(data, log_time=self.clock_ns)

    def on_clock(self, msg: Clock) -> None:
        self._set_clock(stamp_to_ns(msg.clock))

    def _set_clock(self, ns: int) -> None:
        self.clock_ns = ns
        self.server.broadcast_time(ns)

    def _send_scene(self) -> None:
        from foxglove.messages import SceneUpdate

        self.scene.log(SceneUpdate(entities=scene_entities(self.model, self.clock_ns)), log_time=self.clock_ns)

    def _send_latched(self, topic: str) -> None:
        with self.lock:
            kept = list(self.latched[topic])
        for data in kept:
            self.channels[topic].log(data, log_time=self.clock_ns)

    def on_new_subscribers(self) -> None:
        ids = self.new_subscribers.take()
        if self.scene.id() in ids:
            self._send_scene()
        for topic in self.latched:
            if self.channels[topic].id() in ids:
                self._send_latched(topic)

    def resend(self) -> None:
        if self.scene.has_sinks():
            self._send_scene()
        for topic in self.latched:
            if self.channels[topic].has_sinks():
                self._send_latched(topic)

    def destroy_node(self):
        self.server.stop()
        return super().destroy_node()


def main() -> int:
    return run_node(FoxgloveNode)


if __name__ == "__main__":
    sys.exit(main())
