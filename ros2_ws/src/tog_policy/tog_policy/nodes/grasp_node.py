"""The grasp policy node: state in, commands out, one episode after another (see grasp.py)."""

from __future__ import annotations

import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from tog_msgs.action import Grasp
from tog_msgs.msg import EpisodeStatus, GraspIntention, ObjectStates, SynergyCommand
from tog_msgs.srv import ResetEpisode

from tog_policy.checkpoint import CheckpointError, one_line
from tog_policy.goals import goal_problem
from tog_policy.nodes.peers import SIM_NODE_NAME, GraphPeers
from tog_policy.nodes.refusal import SetupError
from tog_policy.runner import PolicyRunner
from tog_ros.common import (
    LATCHED,
    RELIABLE,
    PublishCounts,
    quat_xyzw_to_wxyz,
    stamp_to_ns,
    steady_timer,
)
from tog_ros.stamps import StampJoin
from tog_sim.config import ConfigError, load_config
from tog_sim.constants import FINGER_JOINT_NAMES, INTENTS
from tog_sim.env_config import EnvConfig
from tog_sim.objects import OBJECT_NAMES
from tog_sim.topics import (
    ARM_EFFORT_CMD,
    ARM_TWIST_CMD,
    EPISODE_STATUS,
    HAND_JOINT_TARGETS,
    HAND_SYNERGY_CMD,
    INTENTION,
    JOINT_STATES,
    OBJECTS,
)

IN_FORCE_FRAME = "tog_policy_in_force"
"""frame_id of the /intention messages this node publishes (the intent in force), so it can
tell them from the commands of others."""
GRAPH_WAIT_S = 30.0
"""How long the node waits for the graph: its latched /tog/graph_config, the /sim/reset service and
its answer. DDS discovery has no "done" signal; under load it is slow (a grasp CLI of the test
suite got no /tog/graph_config within 10 s on the 2-core machine at load average 6)."""
HOLD_STEPS_ON_CANCEL = 5
"""Control steps of hold commands after a cancel, before commanding stops."""
WATCHDOG_PERIODS = 5
"""Stop commanding after this many control periods without /joint_states."""
LATCHED_QUIET_S = 0.5
"""``wait_for_latched_intention``: once an /intention message is heard, the later ones of a
latched history are waited for until the topic has been quiet this long (s)."""
DISCOVERY_S = 3.5
"""DDS discovery of a localhost graph is taken as complete once the node is this old (s): it took up
to 3.2 s here (``make bench-discovery``); a refusal that another sim could explain waits for it."""
CONTENTION_POLL_S = 0.5
"""While an episode runs, the command topics' publishers are looked at this often (s)."""


def _feedback(status: EpisodeStatus) -> Grasp.Feedback:
    """Grasp action feedback from one step's episode status."""
    if status.lifted:
        phase = "hold"
    elif status.lift_height_m > 0.02:
        phase = "lift"
    elif status.distance_to_target_m < 0.05:
        phase = "grasp"
    else:
        phase = "approach"
    return Grasp.Feedback(step=status.step, phase=phase, lift_height_m=status.lift_height_m,
                          distance_to_target_m=status.distance_to_target_m)


@dataclass
class EpisodeResult:
    """One episode's outcome, as printed."""

    episode_id: int
    object: str
    intent: str
    seed: int
    success: bool
    lifted: bool
    lift_height_m: float
    distance_to_intent_target_m: float
    distance_to_other_target_m: float
    steps: int
    message: str = ""
    bag_path: str = ""
    canceled: bool = False
    interrupted: bool = False
    sim_node: str = ""
    """The sim the episode ran on: its node and ``sim_instance`` (pid and start time)."""
    sim_instance: str = ""
    contended: bool = False
    """Another publisher was on the command topics during the episode (``contended_by`` names them)."""
    contended_by: list[str] = field(default_factory=list)

    @property
    def intent_correct(self) -> bool:
        return self.distance_to_intent_target_m < self.distance_to_other_target_m

    def line(self) -> str:
        return (f"episode {self.episode_id}: {self.object} {self.intent} seed {self.seed}: "
                f"{'SUCCESS' if self.success else 'FAILED'} lifted={self.lifted} lift={self.lift_height_m:.3f} m "
                f"d_intent={self.distance_to_intent_target_m:.3f} m d_other={self.distance_to_other_target_m:.3f} m"
                + (f" bag {self.bag_path}" if self.bag_path else "")
                + (f" ({self.message})" if self.message else "")
                + (f" [contended: {'; '.join(self.contended_by)}]" if self.contended else ""))

    def as_dict(self) -> dict:
        return asdict(self)


class GraspNode(Node):
    """Answers the sim's states with policy commands; runs episodes on request."""

    def __init__(self, args):
        # No use_sim_time here: every output copies the stamp of the state it answers, and
        # rclpy's /clock-driven time source slowed this node's executor tenfold (measured).
        super().__init__("grasp_policy")
        self.args = args
        try:
            self.env_config = load_config(EnvConfig, args.env_config or None)
        except ConfigError as exc:
            raise SetupError(str(exc)) from exc
        decoder = None
        if self.env_config.hand_action_mode != "joint":
            decoder = _load_decoder(self.env_config)
        checkpoint = None if args.scripted else (args.checkpoint or _default_checkpoint())
        if checkpoint is not None:
            import torch

            # Batch size 1: one intra-op thread. With torch's default (one per core) each act waited
            # on a second thread the loaded machine had no core for: 13.5 ms -> 0.71 ms per act of
            # the shipped policy (2 cores, training running), the actions bit for bit the same.
            torch.set_num_threads(1)
        try:
            self.runner = PolicyRunner(self.env_config, checkpoint, decoder)
        except CheckpointError as exc:
            raise SetupError(f"cannot load the policy: {one_line(exc)}", exit_code=2) from exc
        except (OSError, ValueError) as exc:
            raise SetupError(f"cannot load the policy: {one_line(exc)}") from exc
        self.decoder = decoder
        self.period_s = 1.0 / self.env_config.control_hz
        self.counts = PublishCounts(self)
        self.lock = threading.Lock()
        fast = MutuallyExclusiveCallbackGroup()
        self.pub_twist = self.create_publisher(TwistStamped, ARM_TWIST_CMD, RELIABLE)
        self.pub_synergy = self.create_publisher(SynergyCommand, HAND_SYNERGY_CMD, RELIABLE)
        self.pub_fingers = self.create_publisher(JointState, HAND_JOINT_TARGETS, RELIABLE)
        self.pub_intention = self.create_publisher(GraspIntention, INTENTION, LATCHED)
        # the state topics from the one sim this node binds to (its graph config), the objects from it
        # or the named object source; the node's command topics, and those downstream, to itself
        synergy = decoder is not None
        self.peers = GraphPeers(
            self, (self.pub_twist, self.pub_synergy, self.pub_fingers),
            command_topics=(ARM_TWIST_CMD, HAND_SYNERGY_CMD if synergy else HAND_JOINT_TARGETS),
            downstream_topics=(ARM_EFFORT_CMD, *((HAND_JOINT_TARGETS,) if synergy else ())),
            object_source=args.object_source, allow_shared_commands=args.allow_shared_commands)
        self.peers.subscribe(JointState, JOINT_STATES, self.on_joint_state, RELIABLE, callback_group=fast)
        self.peers.subscribe(ObjectStates, OBJECTS, self.on_objects, RELIABLE, callback_group=fast)
        self.peers.subscribe(EpisodeStatus, EPISODE_STATUS, self.on_status, RELIABLE, callback_group=fast)
        self.create_subscription(GraspIntention, INTENTION, self.on_intention, LATCHED)
        self.peers.subscribe_announcements(LATCHED, self.on_graph_config)
        self._contended: set[str] = set()  # the running episode's contended command topics
        self.unrecorded = 0  # episodes that were to be recorded and were not (the error is logged once)
        self.reset_client = self.create_client(ResetEpisode, "/sim/reset", callback_group=ReentrantCallbackGroup())
        self.graph_config: dict[str, dict] = {}
        self.topic_intent: str | None = None
        self.intention_heard = False
        self._intention_heard_at = 0.0
        self._created_at = time.monotonic()
        self.goal_intent: str | None = None
        self.intent = args.intention
        # state, objects and status of one step share its stamp; a step is answered once all three are in
        self._join = StampJoin((JOINT_STATES, OBJECTS, EPISODE_STATUS), keep=16)
        self._episode: int | None = None  # sim episode id we command
        self._current_object = args.object
        self._answered: tuple[int, tuple] | None = None  # (stamp, published messages) for republishing
        # (stamp, state msg, objects msg, Commands, step number taken): the commands of a step acted
        # on, uncommitted, from its state and objects before its status came (see _act_ahead)
        self._ahead: tuple[int, JointState, ObjectStates, object, int | None] | None = None
        self.answers = {"computed": 0, "acted_ahead": 0}  # steps answered by the policy; of them, acted on ahead
        self._final: EpisodeStatus | None = None
        self._done = threading.Event()
        self.last_state_time = time.monotonic()
        self.watchdog_tripped = ""
        self.recorder = None
        self.record_dir = Path(args.record or args.record_dir)
        self._holding = 0
        self._feedback = None
        self._last_status: EpisodeStatus | None = None
        self._running = threading.Lock()
        self._seed_counter = 0
        self._stopping = threading.Event()  # set by stop(): a running episode ends, serve() returns
        self._interrupted = ""  # why the sim left the running episode (external reset, restart)
        self._episode_stamp = 0  # newest state stamp of the running episode (ns)
        self._episode_start = 0  # stamp of the running episode's first state (ns): step k is k periods on
        self._period_ns = round(1e9 / self.env_config.control_hz)  # the sim's control period (fingerprinted)
        self._watchdog_pauses = 0  # watchdog trips in the running episode (logged once, counted after)
        # The Grasp action lives on a node of its own with a multi-threaded executor: a goal's
        # execute callback blocks for the whole episode while this node keeps answering states.
        self.action_node = rclpy.create_node(f"{self.get_name()}_action")
        self.action_server = ActionServer(self.action_node, Grasp, "/grasp", execute_callback=self.execute_goal,
                                          goal_callback=self.on_goal,
                                          cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                                          callback_group=ReentrantCallbackGroup())
        if args.record:
            from tog_policy.nodes.recorder import EpisodeRecorder
            from tog_sim.bags import BagError, check_writable

            try:
                check_writable(Path(args.record))
            except BagError as exc:
                raise SetupError(str(exc)) from exc
            self.recorder = EpisodeRecorder(self)
        steady_timer(self, self.period_s, self.on_watchdog)
        steady_timer(self, CONTENTION_POLL_S, self.on_contention_poll)

    # ---------------------------------------------------------------- intent

    def on_intention(self, msg: GraspIntention) -> None:
        if msg.header.frame_id == IN_FORCE_FRAME:
            return  # our own republication of the intent in force
        self.intention_heard = True
        self._intention_heard_at = time.monotonic()
        if msg.intention >= len(INTENTS):
            self.get_logger().warning(f"ignored /intention with out-of-range value {msg.intention} "
                                      f"(valid: 0 use, 1 handoff)")
            return
        self.topic_intent = INTENTS[msg.intention]
        if self._episode is not None and not self.args.allow_intent_switch:
            self.get_logger().info(f"intent {self.topic_intent} applies from the next episode")
        elif self._episode is not None:
            self._apply_intent_now()

    def _apply_intent_now(self) -> None:
        """--allow-intent-switch: the policy is conditioned on the new intent from the next step, its
        recurrent state kept (a reset mid-episode would forget the grasp under way). The sim's
        status and success keep judging the episode by the intent it was reset with."""
        self.intent = self.goal_intent or self.topic_intent or self.args.intention
        self.runner.set_intent(self.intent)
        self.publish_intent()

    def intent_in_force(self) -> str:
        """Goal intent > latest /intention > --intention."""
        return self.goal_intent or self.topic_intent or self.args.intention

    def publish_intent(self) -> None:
        msg = GraspIntention(intention=INTENTS.index(self.intent), object_name=self._object)
        msg.header.frame_id = IN_FORCE_FRAME
        latest = self._join.latest(JOINT_STATES)
        if latest is not None:  # sim time: the latest state's stamp
            msg.header.stamp = latest.header.stamp
        self.counts.publish(self.pub_intention, msg)

    # ---------------------------------------------------------------- graph config

    def on_graph_config(self, name: str, fields: dict, gid: bytes | None) -> None:
        """A node's configuration; a sim's goes to the peers (a restart rebinds, a second sim is refused)."""
        if name != SIM_NODE_NAME:
            self.graph_config[name] = fields
            return
        why = self.peers.announced(fields, gid)
        if why:
            self._interrupt(why)

    def _interrupt(self, why: str) -> None:
        """End the running episode now: the sim is no longer in it."""
        with self.lock:
            if self._episode is not None and not self._interrupted:
                self._interrupted = why
                self._done.set()

    def check_graph(self, timeout_s: float = GRAPH_WAIT_S) -> None:
        """Bind to the graph's one sim and refuse a graph whose configuration differs from the
        checkpoint's fingerprint, or whose command topics another publisher shares (see ``GraphPeers``)."""
        deadline = time.monotonic() + timeout_s
        self.peers.bind_sim(deadline, self._check_running, timeout_s)
        need = {"synergy_decoder"} if self.decoder is not None else set()
        while not need <= set(self.graph_config) and time.monotonic() < deadline:
            self._check_running()
            time.sleep(0.05)
        missing = need - set(self.graph_config)
        if missing:
            raise SetupError(f"no /tog/graph_config from {', '.join(sorted(missing))} within {timeout_s} s: "
                             "is the graph up? (ros2 run tog_bringup bringup)")
        try:
            self.check_fingerprint()
        except SetupError:  # bound to the wrong one of two sims? Both are listed once discovery is done
            while time.monotonic() - self._created_at < DISCOVERY_S:
                self._check_running()
                time.sleep(0.05)
            self.peers.check_sims()
            raise
        self.peers.check()

    def check_fingerprint(self) -> None:
        """Refuse a graph field (the bound sim's, the other nodes') that differs from the checkpoint's fingerprint."""
        expected = self.expected_fingerprint()
        configs = {**self.graph_config, SIM_NODE_NAME: self.peers.sim_fields}
        for node, fields in sorted(configs.items()):
            for key, value in fields.items():
                if key in expected and _differs(expected[key], value):
                    raise SetupError(f"graph field {key!r} from node {node!r} is {value!r}, the policy was built "
                                     f"for {expected[key]!r}: start the graph with the checkpoint's configuration")

    def wait_for_latched_intention(self, timeout_s: float = 3.0) -> None:
        """If another node latches /intention, take its value before the first episode.

        DDS discovery has no "done" signal, so this waits until the node is
        ``--intention-wait`` seconds old (or the message arrives) before deciding there is no
        such publisher; then, for a publisher already discovered whose message has not arrived
        yet, up to ``timeout_s`` more."""
        while time.monotonic() - self._created_at < self.args.intention_wait and not self.intention_heard:
            self._check_running()
            time.sleep(0.02)
        deadline = time.monotonic() + timeout_s
        while (self.count_publishers(INTENTION) > 1 and not self.intention_heard
               and time.monotonic() < deadline):
            time.sleep(0.02)
        # The rest of a latched history arrives behind its first message, and the newest one is
        # the intent in force: wait until /intention has been quiet for LATCHED_QUIET_S. A fixed
        # 0.2 s sleep was too short at load average 6 (CI beside a training run: the first
        # episode ran on the older of two latched intents).
        deadline = time.monotonic() + timeout_s
        while (self.intention_heard and time.monotonic() - self._intention_heard_at < LATCHED_QUIET_S
               and time.monotonic() < deadline):
            self._check_running()
            time.sleep(0.02)

    def expected_fingerprint(self) -> dict:
        from tog_sim.graph import graph_fingerprint

        fp = dict(graph_fingerprint(self.env_config))
        if self.decoder is not None:
            fp["synergy_sha256"] = self.decoder.sha256
        if self.runner.policy is not None:
            fp.update({k: v for k, v in self.runner.policy.fingerprint.items() if k in fp})
        return fp

    # ---------------------------------------------------------------- state -> commands

    def on_joint_state(self, msg: JointState) -> None:
        self.last_state_time = time.monotonic()
        stamp = stamp_to_ns(msg.header.stamp)
        if self._episode is not None and self._episode_stamp and stamp < self._episode_stamp - 1_000_000_000:
            self._interrupt("the sim's clock went back: the sim restarted")
        self._episode_stamp = max(self._episode_stamp, stamp)
        self._remember(JOINT_STATES, msg)

    def on_objects(self, msg: ObjectStates) -> None:
        self._remember(OBJECTS, msg)

    def on_status(self, msg: EpisodeStatus) -> None:
        if (self._episode is not None and msg.episode_id > self._episode
                and stamp_to_ns(msg.header.stamp) >= self._episode_stamp):
            self._interrupt(f"the sim started episode {msg.episode_id}: another client reset it (/sim/reset)")
        feedback = self._feedback
        if feedback is not None and self._episode is not None and msg.episode_id == self._episode:
            self._last_status = msg
            feedback(msg)
        with self.lock:
            if msg.done:
                if self._episode is not None and msg.episode_id == self._episode:
                    self._final = msg
                    self._done.set()
                return
        self._remember(EPISODE_STATUS, msg)

    def _remember(self, topic: str, msg) -> None:
        with self.lock:
            stamp = self._join.add(topic, msg)
        self._try_answer(stamp, republish=topic == JOINT_STATES)

    def _try_answer(self, stamp: int, republish: bool = False) -> None:
        """Answer the step at ``stamp`` once its state, objects and status are all in. A state the
        sim republishes (it waits for a command) gets the same answer again, once per state."""
        with self.lock:
            if self._episode is None or self.watchdog_tripped:
                return
            if self._answered is not None and self._answered[0] == stamp:
                if republish:
                    for pub, msg in self._answered[1]:
                        self.counts.publish(pub, msg)
                return
            if self._answered is not None and stamp < self._answered[0]:
                return  # older than what we answered (stamped before the reset or reordered)
            step = self._join.complete(stamp)
            if step is None:
                self._act_ahead(stamp)
                return
            if step[EPISODE_STATUS].episode_id != self._episode:
                return
            state, objects, status = step[JOINT_STATES], step[OBJECTS], step[EPISODE_STATUS]
            try:
                out = self._compute(state, objects, status)
            except (ValueError, IndexError, KeyError) as exc:
                self.get_logger().error(f"cannot build the observation from the messages: {exc}",
                                        throttle_duration_sec=1.0)
                return
            self._answered = (stamp, out)
            for pub, msg in out:
                self.counts.publish(pub, msg)

    def _act_ahead(self, stamp: int) -> None:
        """With the lock held: once a step's state and objects are in but not its status, act on
        them without committing (the sim publishes its status after concluding the step's verdicts,
        which this overlaps: issue 19). Its status then commits the act and sends the commands
        (``_compute``), or, if the step is not to be answered (the episode ended, another episode),
        the act is dropped and the policy is as it was. The step's number, which the scripted grasp
        reads and the status brings, is taken as the stamp's periods since the episode's first
        state (the sim's clock advances one period a step); the status confirms it, or the step is
        computed again."""
        if self._holding or stamp < self._episode_stamp or (self._ahead is not None and self._ahead[0] == stamp):
            return
        state, objects = self._join.get(JOINT_STATES, stamp), self._join.get(OBJECTS, stamp)
        if state is None or objects is None:
            return
        periods, rest = divmod(stamp - self._episode_start, self._period_ns)
        step = periods if rest == 0 and periods >= 0 else None
        if step is None and not self.runner.can_act_ahead_without_step:
            return
        try:
            cmd = self._commands(state, objects, step, commit=False)
        except (ValueError, IndexError, KeyError):
            return  # not logged here: the answer, if one is due, computes again and says why
        self._ahead = (stamp, state, objects, cmd, step)

    def _commands(self, state: JointState, objects: ObjectStates, step: int | None, commit: bool = True):
        """The policy's commands (``runner.Commands``) for a step's state and objects."""
        poses = {n: p for n, p in zip(objects.names, objects.poses)}
        object_poses = [
            (np.array([poses[o].position.x, poses[o].position.y, poses[o].position.z]),
             np.array(quat_xyzw_to_wxyz((poses[o].orientation.x, poses[o].orientation.y,
                                         poses[o].orientation.z, poses[o].orientation.w))))
            for o in OBJECT_NAMES
        ]
        obs = self.runner.observe(state.name, state.position, state.velocity, object_poses, step)
        return self.runner.commands(self.runner.act(obs, commit=commit))

    def _compute(self, state: JointState, objects: ObjectStates, status: EpisodeStatus):
        ahead, self._ahead = self._ahead, None
        if self._holding:
            return self._hold_commands(state)
        if (ahead is not None and ahead[1] is state and ahead[2] is objects  # acted on these very messages
                and ahead[4] in (None, status.step)):  # at this step (a checkpoint does not read it)
            self.runner.commit()
            cmd = ahead[3]
            self.answers["acted_ahead"] += 1
        else:
            cmd = self._commands(state, objects, status.step)
        self.answers["computed"] += 1
        twist = TwistStamped()
        twist.header = state.header
        (twist.twist.linear.x, twist.twist.linear.y, twist.twist.linear.z,
         twist.twist.angular.x, twist.twist.angular.y, twist.twist.angular.z) = (float(x) for x in cmd.twist)
        if cmd.latent is not None:
            hand = SynergyCommand(latent=[float(x) for x in cmd.latent], step=int(status.step))
            hand.header = state.header
            return ((self.pub_twist, twist), (self.pub_synergy, hand))
        hand = JointState(name=list(FINGER_JOINT_NAMES), position=[float(x) for x in cmd.finger_targets])
        hand.header = state.header
        return ((self.pub_twist, twist), (self.pub_fingers, hand))

    def _hold_commands(self, state: JointState):
        """After a cancel: zero twist (the OSC holds the pose), fingers kept or released."""
        self._holding += 1
        twist = TwistStamped()
        twist.header = state.header
        index = {n: k for k, n in enumerate(state.name)}
        if self.args.release_on_cancel:
            from tog_sim.decoders import OPEN_HAND_RAD

            fingers = [float(x) for x in OPEN_HAND_RAD]
        else:
            fingers = [float(state.position[index[n]]) for n in FINGER_JOINT_NAMES]
        hand = JointState(name=list(FINGER_JOINT_NAMES), position=fingers)
        hand.header = state.header
        return ((self.pub_twist, twist), (self.pub_fingers, hand))

    def on_contention_poll(self) -> None:
        """While an episode runs: note another publisher that appears on the command topics (the
        episode is flagged contended; without --allow-shared-commands the next one is refused)."""
        if self._episode is None:
            return
        found = set(self.peers.contended()) - self._contended
        if found:
            self._contended |= found
            self.get_logger().warning(f"another publisher on the command topics mid-episode: {'; '.join(sorted(found))}: "
                                      "this episode is flagged contended")

    def on_watchdog(self) -> None:
        if self._episode is None:
            return
        silent = time.monotonic() - self.last_state_time
        if silent > WATCHDOG_PERIODS * self.period_s and not self.watchdog_tripped:
            self.watchdog_tripped = f"no /joint_states for {silent:.2f} s: stopped commanding"
            self._watchdog_pauses += 1
            if self._watchdog_pauses == 1:  # once per episode; later pauses are counted in the result
                self.get_logger().error(f"{self.watchdog_tripped} (is the sim running?)")
        elif silent <= WATCHDOG_PERIODS * self.period_s and self.watchdog_tripped:
            if self._watchdog_pauses == 1:
                self.get_logger().info("joint states are back: commanding again")
            self.watchdog_tripped = ""

    # ---------------------------------------------------------------- episodes

    @property
    def _object(self) -> str:
        return self._current_object

    def stop(self, timeout_s: float = 5.0) -> None:
        """End a running episode (it reports "interrupted") and wait up to ``timeout_s`` for it."""
        self._stopping.set()
        if self._running.acquire(timeout=timeout_s):
            self._running.release()

    def _check_running(self) -> None:
        """Raise ExternalShutdownException once the context is shut down (SIGTERM) or stop() was called."""
        if self._stopping.is_set() or not self.context.ok():
            raise ExternalShutdownException()

    def reset_sim(self, object_name: str, intent: str, seed: int, timeout_s: float = GRAPH_WAIT_S):
        if not self.reset_client.wait_for_service(timeout_sec=timeout_s):
            raise SetupError("no /sim/reset service: start the graph first (ros2 run tog_bringup bringup)")
        future = self.reset_client.call_async(ResetEpisode.Request(
            object_name=object_name, intention=INTENTS.index(intent), seed=seed))
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise SetupError("/sim/reset did not answer in time")
            time.sleep(0.005)
        response = future.result()
        if not response.success:
            raise SetupError(f"/sim/reset refused: {response.message}")
        return response

    def run_episode(self, object_name: str, seed: int, timeout_s: float, record: bool | None = None,
                    should_cancel=None, on_feedback=None) -> EpisodeResult:
        """Reset, command until the sim reports done (or the timeout, or a cancel), return the outcome.

        ``should_cancel()`` is polled; once it is true the arm holds (zero twist: the OSC holds the
        pose) and the hand keeps or releases its grasp (``--release-on-cancel``) for a few steps,
        then commanding stops and the bag is closed. ``on_feedback(status)`` gets every step's status.
        """
        record = self.recorder is not None if record is None else record
        self._contended = set(self.peers.check())  # refuses a second sim or, unless allowed, shared commands
        self.check_fingerprint()  # the bound sim (a restarted one too) runs what the policy was built for
        sim = self.peers.sim
        if record and self.recorder is None:
            from tog_policy.nodes.recorder import EpisodeRecorder

            self.recorder = EpisodeRecorder(self)  # start() waits for its subscriptions to match
        self.intent = self.intent_in_force()
        self._current_object = object_name
        with self.lock:
            self._episode = None
            self._answered = None
            self._ahead = None
            self._final = None
            self._done.clear()
            self._join.clear()
            self._interrupted = ""
            self._episode_stamp = self._episode_start = 0
            self._watchdog_pauses = 0
        bag = None
        self._holding = 0
        self._feedback = on_feedback
        if record:
            bag = self.record_dir / f"tog_{time.strftime('%Y%m%d-%H%M%S')}_{object_name}_{self.intent}_s{seed}"
            while bag.exists():
                bag = bag.with_name(bag.name + "_")
            from tog_sim.bags import BagError

            try:
                self.recorder.start(bag, {"object": object_name, "intent": self.intent, "seed": str(seed),
                                          "policy": self.runner.kind})
            except (OSError, ValueError, BagError) as exc:  # e.g. the disk is full: the episode runs unrecorded
                if not self.unrecorded:  # once per run; the summary counts them (unrecorded_episodes)
                    self.get_logger().error(f"not recording this episode: {exc} (later episodes that cannot be "
                                            "recorded are counted in the summary)")
                self.unrecorded += 1
                bag = None
        response = self.reset_sim(object_name, self.intent, seed)
        if bag is not None:
            self.recorder.begin_episode(stamp_to_ns(response.start_stamp))
        episode_id = int(response.episode_id)
        self.runner.new_episode(episode_id, object_name, self.intent)
        self.publish_intent()
        with self.lock:
            self._episode = episode_id
            self._episode_stamp = self._episode_start = stamp_to_ns(response.start_stamp)
        self.last_state_time = time.monotonic()
        # the state of the reset may have arrived before we knew the episode id
        with self.lock:
            waiting = self._join.complete_stamps()
        for stamp in waiting:
            self._try_answer(stamp)
        deadline = time.monotonic() + timeout_s
        finished = cancelled = False
        while (not finished and time.monotonic() < deadline and not self._stopping.is_set()
               and self.context.ok()):
            finished = self._done.wait(0.02)
            if not cancelled and should_cancel is not None and should_cancel():
                cancelled = True
                self._holding = 1
            if cancelled and self._holding > HOLD_STEPS_ON_CANCEL:
                break
        with self.lock:
            final, self._episode = self._final, None
            self._feedback = None
        if cancelled:
            status = self._last_status
            result = EpisodeResult(episode_id, object_name, self.intent, seed, False, False,
                                   status.lift_height_m if status else float("nan"),
                                   status.distance_to_target_m if status else float("nan"),
                                   status.distance_to_other_target_m if status else float("nan"),
                                   status.step if status else 0, "canceled: the arm holds, episode stopped")
            result.canceled = True
        elif self._interrupted:
            with self.lock:
                status = self._join.latest(EPISODE_STATUS)
            steps = int(status.step) if status is not None and status.episode_id == episode_id else 0
            result = EpisodeResult(episode_id, object_name, self.intent, seed, False, False, float("nan"),
                                   float("nan"), float("nan"), steps,
                                   f"interrupted: {self._interrupted}", interrupted=True)
        elif not finished or final is None:
            why = ("interrupted: the node is shutting down" if self._stopping.is_set() or not self.context.ok()
                   else self.watchdog_tripped or f"no end of episode within {timeout_s} s")
            result = EpisodeResult(episode_id, object_name, self.intent, seed, False, False, float("nan"),
                                   float("nan"), float("nan"), 0, why)
        else:
            result = EpisodeResult(episode_id, object_name, self.intent, seed, bool(final.success),
                                   bool(final.lifted), final.lift_height_m, final.distance_to_target_m,
                                   final.distance_to_other_target_m, int(final.step))
        if bag is not None:
            result.bag_path = self.close_bag(result, ran_to_end=final is not None and result.message == "")
        result.sim_node, result.sim_instance = (sim.node, sim.instance) if sim is not None else ("", "")
        result.contended, result.contended_by = bool(self._contended), sorted(self._contended)
        return result

    # ---------------------------------------------------------------- Grasp action

    def on_goal(self, goal_request) -> GoalResponse:
        if self._running.locked() and not self.args.queue_goals:
            self.get_logger().warning("rejected a Grasp goal: an episode is running (start with --queue-goals "
                                      "to queue goals instead)")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def execute_goal(self, goal_handle):
        goal = goal_handle.request
        result = Grasp.Result()
        problem = goal_problem(goal.object_name, goal.intention, goal.timeout_s)
        if problem:  # checked as the CLI checks its arguments; the sim is not reset
            result.message = f"invalid goal: {problem}"
            self.get_logger().warning(f"aborted a Grasp goal: {problem}")
            goal_handle.abort()
            return result
        with self._running:
            self.goal_intent = INTENTS[goal.intention]
            try:
                episode = self.run_episode(
                    goal.object_name, self._next_seed(), goal.timeout_s or self.args.timeout, record=goal.record,
                    should_cancel=lambda: goal_handle.is_cancel_requested,
                    on_feedback=lambda st: goal_handle.publish_feedback(_feedback(st)))
            except SetupError as exc:
                result.message = str(exc)
                goal_handle.abort()
                return result
            finally:
                self.goal_intent = None
        result.success = episode.success
        result.lift_height_m = episode.lift_height_m
        result.distance_to_intent_target_m = episode.distance_to_intent_target_m
        result.distance_to_other_target_m = episode.distance_to_other_target_m
        result.bag_path = episode.bag_path
        result.message = episode.message or ("lifted and held" if episode.success else "not lifted and held")
        if episode.canceled:
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        return result

    def _next_seed(self) -> int:
        self._seed_counter += 1
        return self.args.seed + self._seed_counter - 1

    def serve(self) -> None:
        """Serve Grasp goals until shutdown (``--serve``)."""
        self.check_graph()
        self.get_logger().info("serving the Grasp action on /grasp")
        while self.context.ok() and not self._stopping.wait(0.1):
            pass

    def close_bag(self, result: EpisodeResult, ran_to_end: bool = True) -> str:
        """Close the episode's bag once its last messages are in (``ran_to_end``: the sim's done
        state among them); returns the bag directory."""
        from tog_sim import __version__
        from tog_sim.bags import episode_metadata

        self.recorder.wait_quiet(expect_done_status=ran_to_end)
        custom = episode_metadata(
            object=result.object, intent=result.intent, seed=result.seed, success=result.success,
            lift_height_m=result.lift_height_m, distance_to_intent_target_m=result.distance_to_intent_target_m,
            distance_to_other_target_m=result.distance_to_other_target_m, episode_id=result.episode_id,
            policy=self.runner.kind, checkpoint_fingerprint=self.expected_fingerprint(),
            synergy_sha256=getattr(self.decoder, "sha256", "") or "", tog_version=__version__,
            published_by_policy=dict(self.counts.counts))
        path = self.recorder.close(custom)
        if self.recorder.error:
            result.message = (result.message + "; " if result.message else "") + self.recorder.error
        return str(path.parent) if path is not None else ""

    def run_episodes(self, on_result=None) -> list[EpisodeResult]:
        """The CLI's ``--episodes`` episodes; ``on_result(result)`` is called as each one ends."""
        self.check_graph()
        self.wait_for_latched_intention()
        results = []
        for _ in range(self.args.episodes):
            with self._running:
                results.append(self.run_episode(self.args.object, self._next_seed(), self.args.timeout))
            if on_result is not None:
                on_result(results[-1])
            self._check_running()
        return results

    def destroy_node(self):
        self.action_server.destroy()
        self.action_node.destroy_node()
        self.peers.destroy()
        return super().destroy_node()

    def shutdown_recording(self) -> None:
        if self.recorder is not None:
            self.recorder.close_current("shutdown")


def _differs(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return abs(float(a) - float(b)) > 1e-12
        except (TypeError, ValueError):
            return True
    return a != b


def _load_decoder(config: EnvConfig):
    from tog_synergy.artifacts import default_path
    from tog_synergy.models import load_synergy

    try:
        return load_synergy(default_path(config.hand_action_mode, config.stand_in_latent_dim))
    except (OSError, ValueError) as exc:
        raise SetupError(f"cannot load the synergy artifact: {exc} (make synergy)") from exc


def _default_checkpoint() -> str:
    from tog_policy.shipped import default_checkpoint_dir

    path = default_checkpoint_dir()
    if not path.is_dir():
        raise SetupError(f"no shipped policy at {path}; pass --checkpoint DIR or --scripted")
    return str(path)
