"""The grasp policy node: state in, commands out, one episode after another (see grasp.py).

Its ROS I/O: the subscriptions to the one sim it is bound to (``tog_policy.nodes.peers``), the
command publishers, ``/intention``, the sim's ``/sim/reset``, the watchdog and the contention
poll, recording, and the Grasp action (``tog_policy.nodes.grasp_action``). What a step is
answered with, the intent in force and an episode's result are ROS-free, in
``tog_policy.episode``; the policy itself in ``tog_policy.runner``.

A step's objects: the sim's own at the state's stamp, or with ``--object-source NODE`` the
latest ``/objects`` of that node at or before the state's stamp, at most ``--max-objects-age``
seconds of sim time older (default 0.5 s); a step without such objects waits for them (a lockstep
sim, up to that age in wall time) or not (realtime), then is answered with hold commands and counted (the summary's ``stale_objects_held``; ``objects_lag_steps`` counts the
lag, in control periods, of the objects each answered step acted on).

A managed node (``tog_ros.lifecycle``): configure loads the env config, the synergy artifact and
the checkpoint (a refusal fails the transition, naming it; the CLI then exits with its code) and
subscribes to the graph; activate lets it run episodes (``--serve``: accept Grasp goals, once
bound to the graph's sim); deactivate ends a running episode and rejects goals, naming why;
cleanup releases the policy and the subscriptions. Its health is on ``/diagnostics``
(``tog_policy.health``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from tog_msgs.msg import EpisodeStatus, GraspIntention, ObjectStates, SynergyCommand
from tog_msgs.srv import ResetEpisode

from tog_policy.binding import short_gid
from tog_policy.checkpoint import MODEL_FILE, CheckpointError, one_line
from tog_policy.episode import EpisodeResult, EpisodeSteps, Intents
from tog_policy.health import policy_health
from tog_policy.nodes.grasp_action import GraspAction
from tog_policy.nodes.peers import SIM_NODE_NAME, GraphPeers
from tog_policy.nodes.refusal import SetupError
from tog_policy.runner import PolicyRunner
from tog_ros.common import LATCHED, RELIABLE, PublishCounts, quat_xyzw_to_wxyz, steady_timer
from tog_ros.diagnostics import DiagnosticsPublisher, Health, Window
from tog_ros.lifecycle import ManagedNode
from tog_ros.stamps import stamp_to_ns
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
BIND_RETRY_S = 2.0
"""A serving node whose graph check refused the graph tries again this often (s)."""
CONTENTION_POLL_S = 0.5
"""While an episode runs, the command topics' publishers are looked at this often (s)."""


class GraspNode(ManagedNode):
    """Answers the sim's states with policy commands; runs episodes on request."""

    CONFIG_ERRORS = (*ManagedNode.CONFIG_ERRORS, SetupError)

    def __init__(self, args):
        # No use_sim_time here: every output copies the stamp of the state it answers, and
        # rclpy's /clock-driven time source slowed this node's executor tenfold (measured).
        super().__init__("grasp_policy", autostart=not args.no_autostart)
        self.args = args
        self.env_config = self.decoder = self.runner = None  # configure loads them (_load_policy)
        self.period_s = 0.0
        self.counts = PublishCounts(self)
        self.pub_twist = self.create_publisher(TwistStamped, ARM_TWIST_CMD, RELIABLE)
        self.pub_synergy = self.create_publisher(SynergyCommand, HAND_SYNERGY_CMD, RELIABLE)
        self.pub_fingers = self.create_publisher(JointState, HAND_JOINT_TARGETS, RELIABLE)
        self.pub_intention = self.create_publisher(GraspIntention, INTENTION, LATCHED)
        self.steps: EpisodeSteps | None = None  # configure builds them over the policy it loads
        self.peers: GraphPeers | None = None
        self.create_subscription(GraspIntention, INTENTION, self.on_intention, LATCHED)
        self._contended: set[str] = set()  # the running episode's contended command topics
        self.unrecorded = 0  # episodes that were to be recorded and were not (the error is logged once)
        self.reset_client = self.create_client(ResetEpisode, "/sim/reset", callback_group=ReentrantCallbackGroup())
        self.graph_config: dict[str, dict] = {}
        self.intents = Intents(args.intention)
        self.intention_heard = False
        self._intention_heard_at = 0.0
        self._created_at = time.monotonic()
        self.intent = args.intention  # the running episode's
        self._current_object = args.object
        self.last_state_time = time.monotonic()
        self.watchdog_tripped = ""
        self._watchdog_pauses = 0  # watchdog trips in the running episode (logged once, counted after)
        self._error_logged_at = -1.0  # observation errors are logged at most once a second
        self.recorder = None
        self.record_dir = Path(args.record or args.record_dir)
        self.running = threading.Lock()  # held while an episode runs (the CLI's or a Grasp goal's)
        self._seed_counter = 0
        self._stopping = threading.Event()  # set by stop(): a running episode ends, serve() returns
        self.graph_checked = False  # bound to the graph's sim and checked against it (check_graph)
        self._bind_error = ""  # why serve()'s latest check_graph refused the graph
        self.episodes = self.successes = 0
        self._episode_timers: list = []  # the watchdog and the contention poll, while configured
        self._dropped_window = Window()
        self.action = GraspAction(self)
        self.action_node = self.action.node
        self.diagnostics = DiagnosticsPublisher(self, "tog_policy: grasp_policy", self.health)

    # ---------------------------------------------------------------- lifecycle

    def configure(self) -> None:
        """Load the policy (SetupError naming what does not load) and subscribe to the graph."""
        args = self.args
        self.env_config, self.decoder, self.runner = _load_policy(args)
        self.period_s = 1.0 / self.env_config.control_hz
        self.steps = EpisodeSteps(self.runner, self, round(1e9 / self.env_config.control_hz),
                                  objects_may_lag=bool(args.object_source), max_objects_age_s=args.max_objects_age)
        self.peers = self._bind_peers(args)
        if args.record and self.recorder is None:
            self.recorder = _recorder(self, Path(args.record))
        self._episode_timers = [steady_timer(self, self.period_s, self.on_watchdog),
                        steady_timer(self, CONTENTION_POLL_S, self.on_contention_poll)]

    def activate(self) -> None:
        if self.graph_checked:  # bound before (a re-activation); else serve() binds first and says so
            self.get_logger().info("serving the Grasp action on /grasp" if self.args.serve else "active")

    def deactivate(self) -> None:
        if self.steps is not None:
            self.steps.interrupt("the policy was deactivated")

    def cleanup(self) -> None:
        if self.running.locked():
            raise ValueError("an episode is still ending: clean up once it has")
        for timer in self._episode_timers:
            self.destroy_timer(timer)
        self._episode_timers = []
        if self.peers is not None:
            self.peers.destroy()
        self.peers = self.steps = None
        self.env_config = self.decoder = self.runner = None
        self.graph_checked = False

    def not_serving(self) -> str:
        """Why a Grasp goal is refused now ('' when it is not)."""
        if not self.active:
            return f"the policy is {self.lifecycle_state}: activate it (grasp_policy/change_state)"
        if not self.graph_checked:
            return f"the policy is not bound to the graph: {self._bind_error}" if self._bind_error else \
                "the policy is still binding to the graph's sim"
        return ""

    def health(self, window_s: float) -> Health:
        """This node's /diagnostics status (``tog_policy.health.policy_health``)."""
        peers, steps, runner = self.peers, self.steps, self.runner
        dropped = dict(peers.filter.dropped) if peers is not None else {}
        sim = peers.sim.describe() if peers is not None and peers.sim is not None else ""
        # the command topics' publishers as the episode's check would see them now
        publishers, contended = (_command_publishers(peers), peers.contended()) if peers is not None else ({}, [])
        return policy_health(self.lifecycle_state, str(self.transition_error or ""),
                             runner.kind if runner is not None else "", _checkpoint_sha256(runner),
                             self.graph_checked, steps is not None and steps.episode is not None, self.episodes,
                             self.successes, dropped, self._dropped_window.delta(dropped), window_s, sim,
                             publishers, contended, peers is not None and peers.allow_shared_commands)

    def _bind_peers(self, args) -> GraphPeers:
        """The state topics from the one sim this node binds to (its graph config), the objects from
        it or the named object source; the node's command topics, and those downstream, to itself."""
        synergy = self.decoder is not None
        peers = GraphPeers(
            self, (self.pub_twist, self.pub_synergy, self.pub_fingers),
            command_topics=(ARM_TWIST_CMD, HAND_SYNERGY_CMD if synergy else HAND_JOINT_TARGETS),
            downstream_topics=(ARM_EFFORT_CMD, *((HAND_JOINT_TARGETS,) if synergy else ())),
            object_source=args.object_source, allow_shared_commands=args.allow_shared_commands)
        fast = MutuallyExclusiveCallbackGroup()
        peers.subscribe(JointState, JOINT_STATES, self.on_joint_state, RELIABLE, callback_group=fast)
        peers.subscribe(ObjectStates, OBJECTS, self.steps.on_objects, RELIABLE, callback_group=fast)
        peers.subscribe(EpisodeStatus, EPISODE_STATUS, self.steps.on_status, RELIABLE, callback_group=fast)
        peers.subscribe_announcements(LATCHED, self.on_graph_config)
        return peers

    @property
    def answers(self) -> dict[str, int]:
        """Steps answered by the policy; of them, acted on ahead of their status."""
        return self.steps.answers

    # ---------------------------------------------------------------- intent

    def on_intention(self, msg: GraspIntention) -> None:
        if msg.header.frame_id == IN_FORCE_FRAME:
            return  # our own republication of the intent in force
        self.intention_heard = True
        self._intention_heard_at = time.monotonic()
        intent = self.intents.heard(msg.intention)
        if intent is None:
            self.get_logger().warning(f"ignored /intention with out-of-range value {msg.intention} "
                                      f"(valid: 0 use, 1 handoff)")
            return
        episode = self.steps.episode if self.steps is not None else None
        if episode is None:  # said too, so whoever published it sees that it was heard
            self.get_logger().info(f"intent {intent} heard between episodes: the next episode's")
        elif self.args.allow_intent_switch:
            self._apply_intent_now()
        else:
            self.get_logger().info(f"intent {intent} applies from the next episode")

    def _apply_intent_now(self) -> None:
        """--allow-intent-switch: the policy is conditioned on the new intent from the next step, its
        recurrent state kept (a reset mid-episode would forget the grasp under way). The sim's
        status and success keep judging the episode by the intent it was reset with."""
        self.intent = self.intents.in_force()
        self.runner.set_intent(self.intent)
        self.publish_intent()

    def publish_intent(self) -> None:
        msg = GraspIntention(intention=INTENTS.index(self.intent), object_name=self._current_object)
        msg.header.frame_id = IN_FORCE_FRAME
        latest = self.steps.latest_state() if self.steps is not None else None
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
            self.steps.interrupt(why)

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
            self._wait_for_discovery()
            self.peers.check_sims()
            raise
        self._wait_for_discovery()  # another node's command publishers are listed too
        self.peers.check()
        self.graph_checked = True

    def _wait_for_discovery(self) -> None:
        """Until the node is ``DISCOVERY_S`` old: DDS discovery of the localhost graph is complete."""
        while time.monotonic() - self._created_at < DISCOVERY_S:
            self._check_running()
            time.sleep(0.05)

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
        yet, up to ``timeout_s`` more. The rest of a latched history arrives behind its first
        message, and the newest one is the intent in force: it then waits until /intention has
        been quiet for ``LATCHED_QUIET_S`` (a fixed 0.2 s was too short at load average 6: the
        first episode ran on the older of two latched intents)."""
        while time.monotonic() - self._created_at < self.args.intention_wait and not self.intention_heard:
            self._check_running()
            time.sleep(0.02)
        deadline = time.monotonic() + timeout_s
        while (self.count_publishers(INTENTION) > 1 and not self.intention_heard
               and time.monotonic() < deadline):
            time.sleep(0.02)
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

    # ---------------------------------------------------------------- state -> commands (EpisodeSteps' StepIO)

    def on_joint_state(self, msg: JointState) -> None:
        steps = self.steps
        if steps is None:  # a message already queued when cleanup destroyed the subscription
            return
        self.last_state_time = time.monotonic()
        steps.on_state(msg)

    def act(self, state: JointState, objects: ObjectStates, step: int | None, commit: bool = True):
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

    def answer(self, state: JointState, status: EpisodeStatus, cmd) -> tuple:
        """The twist and hand messages of ``cmd``, stamped with the state they answer."""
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

    def hold(self, state: JointState) -> tuple:
        """Zero twist (the OSC holds the pose), fingers kept, or opened after a cancel with
        ``--release-on-cancel``."""
        twist = TwistStamped()
        twist.header = state.header
        index = {n: k for k, n in enumerate(state.name)}
        if self.args.release_on_cancel and self.steps.holding:
            from tog_sim.decoders import OPEN_HAND_RAD

            fingers = [float(x) for x in OPEN_HAND_RAD]
        else:
            fingers = [float(state.position[index[n]]) for n in FINGER_JOINT_NAMES]
        hand = JointState(name=list(FINGER_JOINT_NAMES), position=fingers)
        hand.header = state.header
        return ((self.pub_twist, twist), (self.pub_fingers, hand))

    def publish(self, messages: tuple) -> None:
        for publisher, msg in messages:
            self.counts.publish(publisher, msg)

    def warn(self, text: str) -> None:
        self.get_logger().warning(text)

    def error(self, text: str) -> None:
        now = time.monotonic()
        if now - self._error_logged_at >= 1.0:
            self._error_logged_at = now
            self.get_logger().error(text)

    # ---------------------------------------------------------------- timers

    def on_contention_poll(self) -> None:
        """While an episode runs: note another publisher that appears on the command topics (the
        episode is flagged contended; without --allow-shared-commands the next one is refused)."""
        if self.steps is None or self.steps.episode is None:  # or a tick queued before cleanup
            return
        found = set(self.peers.contended()) - self._contended
        if found:
            self._contended |= found
            self.get_logger().warning(f"another publisher on the command topics mid-episode: {'; '.join(sorted(found))}: "
                                      "this episode is flagged contended")

    def on_watchdog(self) -> None:
        if self.steps is None or self.steps.episode is None:  # or a tick queued before cleanup
            return
        silent = time.monotonic() - self.last_state_time
        if silent > WATCHDOG_PERIODS * self.period_s and not self.watchdog_tripped:
            self.watchdog_tripped = f"no /joint_states for {silent:.2f} s: stopped commanding"
            self.steps.paused = True
            self._watchdog_pauses += 1
            if self._watchdog_pauses == 1:  # once per episode; later pauses are counted in the result
                self.get_logger().error(f"{self.watchdog_tripped} (is the sim running?)")
        elif silent <= WATCHDOG_PERIODS * self.period_s and self.watchdog_tripped:
            if self._watchdog_pauses == 1:
                self.get_logger().info("joint states are back: commanding again")
            self.watchdog_tripped = ""
            self.steps.paused = False

    # ---------------------------------------------------------------- episodes

    def stop(self, timeout_s: float = 5.0) -> None:
        """End a running episode (it reports "interrupted") and wait up to ``timeout_s`` for it."""
        self._stopping.set()
        if self.running.acquire(timeout=timeout_s):
            self.running.release()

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
        if not self.active:
            raise SetupError(f"the policy is {self.lifecycle_state}: activate it (grasp_policy/change_state)")
        record = self.recorder is not None if record is None else record
        self._contended = set(self.peers.check())  # refuses a second sim or, unless allowed, shared commands
        self.check_fingerprint()  # the bound sim (a restarted one too) runs what the policy was built for
        sim = self.peers.sim
        self.intent = self.intents.in_force()
        self._current_object = object_name
        self.steps.reset(on_feedback)
        self.steps.sim_waits = self.peers.sim_waits_for_commands  # lockstep: a step waits for its objects
        self._watchdog_pauses = 0
        bag = self._start_bag(object_name, seed) if record else None
        response = self.reset_sim(object_name, self.intent, seed)
        if bag is not None:
            self.recorder.begin_episode(stamp_to_ns(response.start_stamp))
        episode_id = int(response.episode_id)
        self.runner.new_episode(episode_id, object_name, self.intent)
        self.publish_intent()
        self.last_state_time = time.monotonic()
        self.steps.begin(episode_id, stamp_to_ns(response.start_stamp))
        finished, canceled = self._wait_for_end(timeout_s, should_cancel)
        final = self.steps.end()
        why = ("interrupted: the node is shutting down" if self._stopping.is_set() or not self.context.ok()
               else self.watchdog_tripped or f"no end of episode within {timeout_s} s")
        result = self.steps.result(episode_id, object_name, self.intent, seed, final, canceled=canceled,
                                   finished=finished, unfinished=why)
        if bag is not None:
            result.bag_path = self.close_bag(result, ran_to_end=final is not None and result.message == "")
        result.sim_node, result.sim_instance = (sim.node, sim.instance) if sim is not None else ("", "")
        result.contended, result.contended_by = bool(self._contended), sorted(self._contended)
        self.episodes += 1
        self.successes += int(result.success)
        return result

    def _wait_for_end(self, timeout_s: float, should_cancel) -> tuple[bool, bool]:
        """Wait for the episode's end, the timeout, a stop or a cancel (then a few hold steps);
        (finished, canceled)."""
        deadline = time.monotonic() + timeout_s
        finished = canceled = False
        while (not finished and time.monotonic() < deadline and not self._stopping.is_set()
               and self.context.ok()):
            finished = self.steps.done.wait(0.02)
            if not canceled and should_cancel is not None and should_cancel():
                canceled = True
                self.steps.holding = 1
            if canceled and self.steps.holding > HOLD_STEPS_ON_CANCEL:
                break
        return finished, canceled

    def _start_bag(self, object_name: str, seed: int) -> Path | None:
        """Open the episode's bag (the recorder made on the first recorded episode); None when it
        cannot be recorded (e.g. the disk is full: the episode runs unrecorded, counted)."""
        from tog_sim.bags import BagError

        if self.recorder is None:
            from tog_policy.nodes.recorder import EpisodeRecorder

            self.recorder = EpisodeRecorder(self)  # start() waits for its subscriptions to match
        bag = self.record_dir / f"tog_{time.strftime('%Y%m%d-%H%M%S')}_{object_name}_{self.intent}_s{seed}"
        while bag.exists():
            bag = bag.with_name(bag.name + "_")
        try:
            self.recorder.start(bag, {"object": object_name, "intent": self.intent, "seed": str(seed),
                                      "policy": self.runner.kind})
        except (OSError, ValueError, BagError) as exc:
            if not self.unrecorded:  # once per run; the summary counts them (unrecorded_episodes)
                self.get_logger().error(f"not recording this episode: {exc} (later episodes that cannot be "
                                        "recorded are counted in the summary)")
            self.unrecorded += 1
            return None
        return bag

    def next_seed(self) -> int:
        self._seed_counter += 1
        return self.args.seed + self._seed_counter - 1

    def serve(self) -> None:
        """Serve Grasp goals until shutdown (``--serve``): whenever the node is active and not yet
        bound (at start-up, after a cleanup), bind to the graph's sim first (``check_graph``);
        goals are accepted while it is active and bound. A graph that ``check_graph`` refuses (no
        sim yet, a fingerprint mismatch, another publisher on the command topics) ends no server:
        the reason is logged and answered to every goal (``not_serving``) and the binding is tried
        again every ``BIND_RETRY_S``."""
        while self.context.ok() and not self._stopping.is_set():
            if self.active and not self.graph_checked:
                try:
                    self.check_graph()
                except SetupError as exc:
                    if str(exc) != self._bind_error:
                        self.get_logger().error(f"not serving the Grasp action yet: {exc}; retrying every "
                                                f"{BIND_RETRY_S:g} s")
                    self._bind_error = str(exc)
                    self._stopping.wait(BIND_RETRY_S)
                    continue
                self._bind_error = ""
                self.get_logger().info("serving the Grasp action on /grasp")
            self._stopping.wait(0.1)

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
            with self.running:
                results.append(self.run_episode(self.args.object, self.next_seed(), self.args.timeout))
            if on_result is not None:
                on_result(results[-1])
            self._check_running()
        return results

    def destroy_node(self):
        self.action.destroy()
        return super().destroy_node()  # cleanup() releases the peers

    def shutdown_recording(self) -> None:
        if self.recorder is not None:
            self.recorder.close_current("shutdown")


def _command_publishers(peers: GraphPeers) -> dict[str, list[str]]:
    """Per command and downstream topic, the publishers the graph lists there besides this node,
    each as ``node participant.entity`` (what ``GraphPeers.contended`` names)."""
    return {topic: [f"{node} {short_gid(gid)}" for node, gid in peers.publishers_of(topic) if gid not in peers.own_gids]
            for topic in (*peers.command_topics, *peers.downstream_topics)}


def _checkpoint_sha256(runner) -> str:
    """The sha256 of the loaded checkpoint's weights, as its meta.json records them ('' for none)."""
    if runner is None or runner.policy is None:
        return ""
    return str(runner.policy.checkpoint.meta.get("sha256", {}).get(MODEL_FILE, ""))


def _differs(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return abs(float(a) - float(b)) > 1e-12
        except (TypeError, ValueError):
            return True
    return a != b


def _load_policy(args) -> tuple[EnvConfig, object, PolicyRunner]:
    """(the running sim's EnvConfig, the synergy decoder or None, the policy runner); SetupError
    naming what does not load (exit code 2 for a checkpoint that does not load whole)."""
    try:
        env_config = load_config(EnvConfig, args.env_config or None)
    except ConfigError as exc:
        raise SetupError(str(exc)) from exc
    decoder = _load_decoder(env_config) if env_config.hand_action_mode != "joint" else None
    checkpoint = None if args.scripted else (args.checkpoint or _default_checkpoint())
    if checkpoint is not None:
        import torch

        # Batch size 1: one intra-op thread. With torch's default (one per core) each act waited
        # on a second thread the loaded machine had no core for: 13.5 ms -> 0.71 ms per act of
        # the shipped policy (2 cores, training running), the actions bit for bit the same.
        torch.set_num_threads(1)
    try:
        return env_config, decoder, PolicyRunner(env_config, checkpoint, decoder)
    except CheckpointError as exc:
        raise SetupError(f"cannot load the policy: {one_line(exc)}", exit_code=2) from exc
    except (OSError, ValueError) as exc:
        raise SetupError(f"cannot load the policy: {one_line(exc)}") from exc


def _recorder(node: GraspNode, record_dir: Path):
    """The ``--record`` recorder, once ``record_dir`` is known to be writable."""
    from tog_policy.nodes.recorder import EpisodeRecorder
    from tog_sim.bags import BagError, check_writable

    try:
        check_writable(record_dir)
    except BagError as exc:
        raise SetupError(str(exc)) from exc
    return EpisodeRecorder(node)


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
