"""``tog_sim foxglove``: a Foxglove WebSocket client (the public protocol, ``websockets``) on the
live graph, decoding what it gets the way the Foxglove app does: CDR by the advertised
``ros2msg`` schema, the scene by its protobuf descriptor.

One bringup (``--foxglove``, the sim's camera on where offscreen GL exists) per module, on a
fresh ROS_DOMAIN_ID, with a scripted grasp episode running while the client listens.
"""

from __future__ import annotations

import base64
import contextlib
import json
import re
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from rosutil import Process, fresh_domain_id, ros_available, ros_env, wait_until

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

STREAMING = ("/joint_states", "/objects", "/episode_status", "/tf", "/clock")
LATCHED = ("/tf_static", "/robot_description", "/tog/graph_config")
SCENE = "/tog/scene"
CAMERA = "/camera/image/compressed"


def camera_available() -> bool:
    from tog_sim.offscreen import default_offscreen_gl

    return default_offscreen_gl() in ("osmesa", "egl")


class FoxgloveClient:
    """The Foxglove WebSocket protocol, client side: serverInfo, advertise, subscribe, message data."""

    def __init__(self, url: str):
        from websockets.sync.client import connect

        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                                    open_timeout=20, max_size=None))
        self.channels: dict[int, dict] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}  # topic -> [(log time ns, payload)]
        self.server_info: dict = {}
        self.time_ns: int | None = None
        self._sub_to_channel: dict[int, int] = {}

    def pump(self, seconds: float) -> None:
        """Read whatever arrives for ``seconds``."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "serverInfo":
                    self.server_info = op
                elif op["op"] == "advertise":
                    for channel in op["channels"]:
                        self.channels[channel["id"]] = channel
            elif frame[0] == 1:  # message data: subscription id, log time, payload
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                topic = self.channels[self._sub_to_channel[sub]]["topic"]
                self.messages.setdefault(topic, []).append((log_time, bytes(frame[13:])))
            elif frame[0] == 2:  # time
                self.time_ns = struct.unpack_from("<Q", frame, 1)[0]

    def subscribe_all(self) -> None:
        subs = []
        for channel_id in self.channels:
            sub = len(self._sub_to_channel) + 1
            self._sub_to_channel[sub] = channel_id
            subs.append({"id": sub, "channelId": channel_id})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def channel(self, topic: str) -> dict:
        return next(c for c in self.channels.values() if c["topic"] == topic)

    def got(self, topic: str) -> list[tuple[int, bytes]]:
        return self.messages.get(topic, [])

    def close(self) -> None:
        self._stack.close()


def ros2msg_decoder(channel: dict):
    """A function CDR bytes -> message, built only from the channel's advertised ros2msg schema."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg", channel
    store = get_typestore(Stores.EMPTY)
    parts = re.split(r"^=+\s*$", channel["schema"], flags=re.MULTILINE)
    types = dict(get_types_from_msg(parts[0], channel["schemaName"]))
    for part in parts[1:]:
        header, _, body = part.strip().partition("\n")
        assert header.startswith("MSG: "), header
        name = header[5:].strip()
        pkg, _, short = name.partition("/")
        types.update(get_types_from_msg(body, f"{pkg}/msg/{short}"))
    store.register(types)
    return lambda data: store.deserialize_cdr(data, channel["schemaName"])


def protobuf_decoder(channel: dict):
    """A function bytes -> protobuf message, from the channel's advertised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf", channel
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
    return cls.FromString


@pytest.fixture(scope="module")
def served():
    """bringup --foxglove (port 0), a client subscribed to every channel, and one grasp episode
    (scripted) run while it listens."""
    domain = fresh_domain_id()
    env = ros_env(domain)
    args = ["ros2", "run", "tog_bringup", "bringup", "--foxglove", "-p", "foxglove:port:=0"]
    if camera_available():
        args += ["-p", "sim:camera_hz:=5.0"]
    client = None
    bringup = Process(args, env=env)
    try:
        line = bringup.wait_for_line("Foxglove WebSocket server on ws://", timeout_s=60)
        url = re.search(r"ws://[^:]+:\d+", line).group(0)
        client = FoxgloveClient(url)
        wait_until(lambda: client.pump(0.2) or {*STREAMING, *LATCHED, SCENE} <= {c["topic"] for c in
                                                                              client.channels.values()},
                   30.0, what="the server advertising the graph's channels")
        client.subscribe_all()
        grasp = Process(["ros2", "run", "tog_policy", "grasp", "--intention", "use", "--object", "hammer",
                         "--scripted", "--seed", "4", "--timeout", "180"], env=env)
        with grasp:
            wait_until(lambda: client.pump(0.5) or grasp.proc.poll() is not None, 240.0,
                       what="the grasp episode to finish")
        assert grasp.proc.returncode == 0, grasp.output
        client.pump(1.5)  # the latched topics and the scene are resent each second
        yield {"client": client, "bringup": bringup, "url": url}
    finally:
        if client is not None:
            client.close()
        code = bringup.stop(timeout_s=15)
        assert code == 0, bringup.output
        assert "Traceback" not in bringup.output, bringup.output


def test_binds_localhost_and_advertises_the_graph(served):
    client = served["client"]
    assert served["url"].startswith("ws://127.0.0.1:")
    assert "time" in client.server_info["capabilities"]
    topics = {c["topic"]: c for c in client.channels.values()}
    for topic in (*STREAMING, *LATCHED):
        assert topics[topic]["encoding"] == "cdr" and topics[topic]["schemaEncoding"] == "ros2msg", topic
    assert topics["/robot_description"]["schemaName"] == "std_msgs/msg/String"
    assert topics["/objects"]["schemaName"] == "tog_msgs/msg/ObjectStates"
    assert topics[SCENE]["schemaName"] == "foxglove.SceneUpdate"


def test_every_channel_decodes_while_the_episode_runs(served):
    from tog_sim import constants as C
    from tog_sim.objects import OBJECT_NAMES

    client = served["client"]
    decoded = {}
    for topic in (*STREAMING, *LATCHED):
        assert len(client.got(topic)) >= (3 if topic in STREAMING else 1), topic
        decode = ros2msg_decoder(client.channel(topic))
        decoded[topic] = [decode(data) for _, data in client.got(topic)]
    joints = decoded["/joint_states"][-1]
    assert list(joints.name) == list(C.ALL_JOINT_NAMES) and len(joints.position) == 26
    assert list(decoded["/objects"][-1].names) == list(OBJECT_NAMES)
    steps = [s.step for s in decoded["/episode_status"] if s.object_name == "hammer"]
    assert max(steps) >= 100 and len(set(steps)) >= 100, "the episode's states did not stream live"
    assert {"palm", "hammer", "gen3_bracelet"} <= {t.child_frame_id for t in decoded["/tf"][-1].transforms}
    assert {t.child_frame_id for t in decoded["/tf_static"][-1].transforms} >= {"base_link"}
    urdf = decoded["/robot_description"][-1].data
    assert urdf.startswith("<?xml") and '<robot name="tog_gen3_rh8d">' in urdf
    assert {json.loads(m.data)["node"] for m in decoded["/tog/graph_config"]} >= {"sim", "osc"}
    # Messages carry sim time, and the server's time follows /clock.
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in decoded["/clock"]]
    assert client.time_ns is not None and client.time_ns <= max(clock) and client.got("/clock")[-1][0] == max(clock)
    if camera_available():
        frames = [ros2msg_decoder(client.channel(CAMERA))(data) for _, data in client.got(CAMERA)]
        assert len(frames) >= 3 and frames[-1].format == "jpeg" and bytes(frames[-1].data[:2]) == b"\xff\xd8"
    else:
        assert "camera off" in served["bringup"].output


def test_scene_entities_sit_where_the_sim_has_the_geoms(served):
    """One SceneUpdate: each entity's primitives, placed by the /tf frame they are locked to, at the
    geoms' positions and axes that MuJoCo computes from the same step's joint and object states."""
    import mujoco

    from tog_ros.stamps import stamp_to_ns
    from tog_sim import constants as C
    from tog_sim.objects import OBJECT_NAMES
    from tog_sim.scene import build_model

    client = served["client"]
    scene = protobuf_decoder(client.channel(SCENE))(client.got(SCENE)[-1][1])
    decode = {t: ros2msg_decoder(client.channel(t)) for t in ("/tf", "/joint_states", "/objects")}
    tf = decode["/tf"](client.got("/tf")[-1][1])
    stamp = stamp_to_ns(tf.transforms[0].header.stamp)
    joints = next(m for m in map(decode["/joint_states"], (d for _, d in client.got("/joint_states")))
                  if stamp_to_ns(m.header.stamp) == stamp)
    objects = next(m for m in map(decode["/objects"], (d for _, d in client.got("/objects")))
                   if stamp_to_ns(m.header.stamp) == stamp)
    model = build_model()
    data = mujoco.MjData(model)
    for name, q in zip(joints.name, joints.position):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = q
    for name, pose in zip(objects.names, objects.poses):
        a = model.jnt_qposadr[model.joint(f"{name}_free").id]
        o = pose.orientation
        data.qpos[a:a + 7] = [pose.position.x, pose.position.y, pose.position.z, o.w, o.x, o.y, o.z]
    mujoco.mj_kinematics(model, data)
    frames = {t.child_frame_id: t.transform for t in tf.transforms}

    def to_base(frame: str, pose) -> tuple[np.ndarray, np.ndarray]:
        t = frames[frame]
        rot_frame, rot_local = np.zeros(9), np.zeros(9)
        mujoco.mju_quat2Mat(rot_frame, [t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z])
        o = pose.orientation
        mujoco.mju_quat2Mat(rot_local, [o.w, o.x, o.y, o.z])
        r = rot_frame.reshape(3, 3)
        pos = r @ [pose.position.x, pose.position.y, pose.position.z] + [t.translation.x, t.translation.y,
                                                                         t.translation.z]
        return pos, r @ rot_local.reshape(3, 3)

    entities = {e.id: e for e in scene.entities}
    bodies = sorted({int(model.geom_bodyid[g]) for g in range(model.ngeom)} - {0})
    assert set(entities) == {model.body(b).name for b in bodies}
    assert {*C.ARM_BODY_NAMES, *OBJECT_NAMES, C.PALM_BODY} <= set(entities)
    worst = 0.0
    for b in bodies:
        entity = entities[model.body(b).name]
        assert entity.frame_locked and entity.frame_id == model.body(b).name
        placed = [to_base(entity.frame_id, prim.pose) for prim in (*entity.cubes, *entity.cylinders)]
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b
                 and model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE]
        assert len(placed) == len(geoms), entity.id
        for g in geoms:  # each box/cylinder/capsule: a primitive at its centre, with its z axis
            centre, axes = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
            err = min(max(np.max(np.abs(pos - centre)), np.max(np.abs(rot[:, 2] - axes[:, 2]))) for pos, rot in placed)
            worst = max(worst, err)
    assert worst < 1e-6, f"scene primitive vs MuJoCo geom: {worst:.2e} (m or axis component)"


def test_a_late_client_gets_the_latched_topics_and_the_scene(served):
    client = FoxgloveClient(served["url"])
    try:
        wait_until(lambda: client.pump(0.2) or {SCENE, *LATCHED} <= {c["topic"] for c in client.channels.values()},
                   20.0, what="the advertisement")
        client.subscribe_all()
        wait_until(lambda: client.pump(0.2) or all(client.got(t) for t in (SCENE, *LATCHED)), 10.0,
                   what="the scene and the latched topics on a late subscription")
    finally:
        client.close()


def test_bad_parameters_are_refused_with_the_reason():
    env = ros_env(fresh_domain_id())
    for args, message in ((["-p", "topics:=['/nope']"], "unknown topics /nope; valid: /clock"),
                          (["-p", "port:=70000"], "port must be in 0..65535")):
        result = subprocess.run(["ros2", "run", "tog_sim", "foxglove", "--ros-args", *args], capture_output=True,
                                text=True, timeout=60, env=env)
        assert result.returncode == 1 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_a_hundred_clients_come_and_go_with_no_error_and_flat_memory():
    """100 clients in turn connect, subscribe to every channel, take what comes and disconnect: the
    server logs no error (each disconnect calls the listener's ``on_unsubscribe`` once per channel)
    and its RSS ends within 5% of what it was before the first client (114.7 -> 117.5 MiB measured)."""
    import psutil

    env = ros_env(fresh_domain_id())
    node = Process([sys.executable, "-m", "tog_sim.nodes.foxglove", "--ros-args", "-p", "port:=0"], env=env)
    with node:
        line = node.wait_for_line("Foxglove WebSocket server on ws://", timeout_s=60)
        url = re.search(r"ws://[^:]+:\d+", line).group(0)
        server = psutil.Process(node.proc.pid)
        start_rss = server.memory_info().rss
        for _ in range(100):
            client = FoxgloveClient(url)
            try:
                wait_until(lambda c=client: c.pump(0.1) or SCENE in {ch["topic"] for ch in c.channels.values()},
                           20.0, what="the advertisement")
                client.subscribe_all()
                client.pump(0.1)
            finally:
                client.close()
        time.sleep(1.0)  # not a wait: no message marks the end of the last disconnect's handling; RSS after it
        end_rss = server.memory_info().rss
    errors = [ln for ln in node.lines if "rror" in ln or "Traceback" in ln]
    assert not errors, "\n".join(errors[:10])
    assert end_rss <= 1.05 * start_rss, f"RSS {start_rss / 2**20:.1f} -> {end_rss / 2**20:.1f} MiB over 100 clients"
