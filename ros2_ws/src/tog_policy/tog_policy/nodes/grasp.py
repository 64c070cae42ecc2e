"""``ros2 run tog_policy grasp --intention {use,handoff}``: run the grasp policy on the graph.

Loads the checkpoint (``--checkpoint DIR``, default the shipped policy; ``--scripted`` runs the
scripted grasp instead), checks it against the running graph (observation/action layout, and
the configuration fingerprint every node publishes on ``/tog/graph_config``), then for each
episode resets the sim (``/sim/reset``), answers every ``/joint_states`` + ``/objects`` pair of
the episode with ``/arm/twist_cmd`` and ``/hand/synergy_cmd`` (or ``/hand/joint_targets`` in
joint mode) stamped with the state's stamp. It acts on a step's state and objects as soon as
both are in, without committing, and the step's ``/episode_status`` then commits the act and
sends the commands (or drops it: the episode ended); the summary counts ``answers``
(``computed``, ``acted_ahead``).

Results stream as they come: each episode, as it ends, prints one JSON line on stdout (its
result; a readable line goes to stderr), and ``--results FILE`` appends the same line to FILE
(flushed and synced, so a kill loses nothing already reported). The last stdout line is the
JSON summary, also when Ctrl-C ends the run: it then covers the episodes that completed and
says ``"interrupted": true``. Exit code: 0 if every episode succeeded, 1 otherwise (or a graph it
refuses), 2 on bad arguments (a checkpoint that does not load whole among them: one line naming
the file), 130 when interrupted (Ctrl-C) mid-run; ``--serve`` exits 0 on Ctrl-C.

One sim per policy: the node binds to the sim whose ``/tog/graph_config`` it checked (its DDS
participant and node, ``tog_policy.nodes.peers``) and takes ``/joint_states``, ``/episode_status``
and ``/objects`` only from it (``--object-source NODE``: the objects from that node instead);
other publishers' messages are dropped, counted per topic and named in the summary
(``dropped``), which also names the sim (``sim``), as each result does (``sim_node``,
``sim_instance``). A step acts on the sim's objects of its own stamp; with ``--object-source``, on
the latest objects at or before the state's stamp (a perception node lags the state), at most
``--max-objects-age`` seconds of sim time older (default 0.5): a lockstep sim's step without such
objects waits for them up to that long in wall time, a realtime sim's not at all, and is then
answered with hold commands, counted (``stale_objects_held``); ``objects_lag_steps`` counts the
control periods by which the objects of each answered step lagged its state. Two sims on the graph are refused, naming both. The command topics are the
policy's alone: another publisher on them (or a second one downstream, on ``/arm/effort_cmd``) is
refused before each episode, or with ``--allow-shared-commands`` flags the episode
(``contended``, ``contended_by``; the summary counts ``contended_episodes``); one that appears
mid-episode flags that episode.

``--composed`` runs the graph's sim, osc and synergy decoder in this process too (no bringup; the
same nodes and parameters), their messages handed over in the process wherever no other process
listens (``tog_ros.intra``); the summary then counts them (``intra_process``).

The policy is a managed (lifecycle) node (``tog_ros.lifecycle``): a plain run configures and
activates it at start-up, and so does ``--serve`` unless ``--no-autostart`` leaves it unconfigured
for a lifecycle manager (``grasp_policy/change_state``); it accepts goals only while active.

Intent precedence: a Grasp action goal's intent, then the latest ``/intention``, then
``--intention``. An intent that arrives mid-episode applies from the next episode, unless
``--allow-intent-switch`` (the policy was not trained on intent switches mid-episode). The
intent in force is published on ``/intention`` (transient local). Before the first episode the
node waits up to ``--intention-wait`` seconds (default 4) for a latched ``/intention``: DDS
discovery has no "done" signal, and on localhost it took up to 3.2 s here (``make
bench-discovery``; Fast DDS announces a participant every 3 s). One that arrives later applies
from the next episode.
"""

from __future__ import annotations

import signal
import sys

_SIGINT_WHILE_LOADING: list[int] = []


def _exit_while_loading(signum, _frame) -> None:
    """Ctrl-C while the heavy imports are still loading: exit 130 quietly (rclpy installs its own
    handler once it starts). Inside a C extension's initialisation (mujoco, numpy) the exit
    surfaces as an ImportError, which ``_quiet_if_interrupted`` turns back into exit 130."""
    _SIGINT_WHILE_LOADING.append(signum)
    sys.exit(130)


def _quiet_if_interrupted(exc: ImportError) -> None:
    if _SIGINT_WHILE_LOADING:
        sys.exit(130)
    raise exc


signal.signal(signal.SIGINT, _exit_while_loading)

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402

try:
    import numpy as np

    from tog_policy.episode import MAX_OBJECTS_AGE_S
    from tog_policy.goals import ECHO_CHARS, MAX_TIMEOUT_S, timeout_problem
    from tog_sim.constants import INTENTS
    from tog_sim.objects import OBJECT_NAMES
except ImportError as _exc:
    _quiet_if_interrupted(_exc)
if _SIGINT_WHILE_LOADING:
    sys.exit(130)


def _cut(message: str) -> str:
    """``message`` with every run of more than ``ECHO_CHARS`` non-blank characters (a value echoed
    back: an argument, a path) cut to its first ``ECHO_CHARS`` and a count of the rest."""
    return re.sub(rf"\S{{{ECHO_CHARS + 1},}}",
                  lambda m: f"{m.group(0)[:ECHO_CHARS]}... (+{len(m.group(0)) - ECHO_CHARS} characters)", message)


def _error(message) -> None:
    print(f"grasp: error: {_cut(str(message))}", file=sys.stderr, flush=True)


class _Parser(argparse.ArgumentParser):
    """argparse, with every value it echoes in an error cut to ``ECHO_CHARS`` characters."""

    def error(self, message: str):
        super().error(_cut(message))


def parse_args(argv: list[str] | None):
    """The CLI; bad values exit 2 with the valid ones listed (argparse's own convention)."""
    parser = _Parser(prog="ros2 run tog_policy grasp", description=__doc__.splitlines()[0])
    parser.add_argument("--intention", required=True, choices=INTENTS, help="post-grasp intent")
    parser.add_argument("--object", default="hammer", choices=OBJECT_NAMES, help="object to grasp")
    parser.add_argument("--episodes", type=int, default=1, help="number of episodes (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (then +1 each)")
    parser.add_argument("--checkpoint", default=None, help="policy checkpoint directory (default: shipped policy)")
    parser.add_argument("--scripted", action="store_true", help="run the scripted grasp, not a learned policy")
    parser.add_argument("--env-config", default="package://tog_sim/config/env.yaml",
                        help="EnvConfig YAML of the running sim (default: the graph's, tog_sim/config/env.yaml); "
                             "'' = EnvConfig defaults")
    parser.add_argument("--timeout", type=float, default=60.0, help="wall-clock limit per episode (s, in (0, 3600])")
    parser.add_argument("--object-source", default="", metavar="NODE",
                        help="take /objects from this node only (a perception node, by name; default: the sim the "
                             "policy is bound to, which also gives /joint_states and /episode_status)")
    parser.add_argument("--max-objects-age", type=float, default=MAX_OBJECTS_AGE_S, metavar="S",
                        help="with --object-source: act on the latest /objects at or before a state if at most S "
                             f"seconds of sim time older (default {MAX_OBJECTS_AGE_S:g}; the camera model's latency "
                             "is up to 0.16 s); without such objects a lockstep step waits up to S seconds of wall "
                             "time for them, then holds the arm and hand for that step (realtime: holds at once)")
    parser.add_argument("--allow-shared-commands", action="store_true",
                        help="run although another node publishes on the command topics (its commands race the "
                             "policy's): each such episode's result says contended (default: refuse)")
    parser.add_argument("--results", default=None, metavar="FILE",
                        help="append each episode's JSON line, and the summary, to FILE as they come")
    parser.add_argument("--intention-wait", type=float, default=4.0, metavar="S",
                        help="at start-up, wait up to S seconds for another node's latched /intention before the "
                             "first episode (DDS discovery on localhost took up to 3.2 s here: make "
                             "bench-discovery); it returns as soon as one arrives; 0 = do not wait")
    parser.add_argument("--allow-intent-switch", action="store_true",
                        help="apply a new /intention mid-episode (untrained behaviour): the policy's input "
                             "changes, its memory is kept; the sim still judges the episode by the intent "
                             "it was reset with")
    parser.add_argument("--record", default=None, metavar="DIR", help="record each episode as an MCAP bag in DIR")
    parser.add_argument("--record-dir", default="bags", help="where Grasp goals with record=true write bags")
    parser.add_argument("--serve", action="store_true",
                        help="run no episodes of its own: serve the Grasp action (/grasp) until Ctrl-C")
    parser.add_argument("--no-autostart", action="store_true",
                        help="--serve: leave the node unconfigured for a lifecycle manager (grasp_policy/change_state: "
                             "configure loads the checkpoint, activate accepts goals); default: configure and "
                             "activate at start-up")
    parser.add_argument("--queue-goals", action="store_true", help="queue a Grasp goal that arrives mid-episode "
                        "(default: reject it)")
    parser.add_argument("--release-on-cancel", action="store_true",
                        help="open the hand when a goal is canceled (default: keep the grasp)")
    parser.add_argument("--composed", action="store_true",
                        help="run the graph's sim, osc and synergy decoder in this process too, on the policy's "
                             "executor, a message between them handed over in the process where no other process "
                             "listens (tog_ros.intra): no bringup needed (and none on this ROS domain: two "
                             "sims would answer one /sim/reset), lockstep episodes several times faster "
                             "(make bench-lockstep)")
    parser.add_argument("--no-intra-process", action="store_true",
                        help="--composed: every message through DDS, also between the nodes of this process")
    parser.add_argument("--params-file", default=None, metavar="YAML",
                        help="--composed: the graph nodes' ROS parameters (default: tog_bringup's config/graph.yaml)")
    parser.add_argument("--executor", choices=("events", "single", "multi"), default=None,
                        help="executor of the node answering states (default events, or $TOG_EXECUTOR: "
                             "tog_ros.executors.GRASP_DEFAULT_EXECUTOR; the Grasp action's node always runs on a "
                             "multi-threaded one: its execute callback blocks for an episode)")
    args, ros_args = parser.parse_known_args(argv)
    if not 1 <= args.episodes <= MAX_EPISODES:
        parser.error(f"--episodes must be in [1, {MAX_EPISODES}]")
    if args.seed < 0 or args.seed + args.episodes > 2**32:
        parser.error("--seed must be in [0, 2**32 - episodes] (episode k runs seed + k; the sim's seed is uint32)")
    if timeout_problem(args.timeout, "--timeout", zero_means_default=False):  # the Grasp goal's check
        parser.error(f"--timeout must be a number of seconds in (0, {MAX_TIMEOUT_S:g}]")
    if not 0.0 <= args.max_objects_age <= 10.0:  # also refuses nan
        parser.error("--max-objects-age must be in [0, 10] seconds")
    if not 0.0 <= args.intention_wait <= 60.0:  # also refuses nan
        parser.error("--intention-wait must be in [0, 60] seconds")
    if args.no_autostart and not args.serve:
        parser.error("--no-autostart is for --serve (the episodes of a plain run start at once)")
    if args.scripted and args.checkpoint:
        parser.error("--scripted and --checkpoint exclude each other")
    if (args.params_file is not None or args.no_intra_process) and not args.composed:
        parser.error("--params-file and --no-intra-process are for --composed (a graph started by bringup has its own)")
    if args.composed and args.executor == "multi":
        parser.error("--composed needs a single-threaded executor (events or single): the graph's nodes "
                     "are delivered their messages on the thread that spins them")
    unknown = [a for a in ros_args if not a.startswith("--ros-args")] if "--ros-args" not in ros_args else []
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    return args, ros_args


MAX_EPISODES = 1_000_000
"""Most episodes one run takes (a bound, not a budget: a mistyped count fails fast)."""


class ResultStream:
    """Each episode's result out as it ends: a JSON line on stdout (and in ``--results FILE``),
    a readable line on stderr; the summary of what completed, last."""

    def __init__(self, path: str | None):
        self.results: list = []
        self.file = None
        if path is not None:
            self.file = open(path, "a", encoding="utf-8")  # noqa: SIM115 - open for the whole run
        self.file_error = ""
        self.missing = 0  # lines not in --results after a failed write (the summary says how many)

    def add(self, result) -> None:
        self.results.append(result)
        print(result.line(), file=sys.stderr, flush=True)
        self.emit(json.dumps(result.as_dict()))

    def emit(self, line: str) -> None:
        print(line, flush=True)
        if self.file is None:
            if self.file_error:
                self.missing += 1
            return
        try:
            self.file.write(line + "\n")
            self.file.flush()
            os.fsync(self.file.fileno())
        except OSError as exc:  # a full disk: say it once, stop writing the file, run on (the summary says it again)
            self.file_error = f"--results {self.file.name}: {exc.strerror or exc}; no longer written"
            self.missing += 1
            _error(self.file_error)
            self.close()

    def summary(self, node, interrupted: bool, bus=None, stopped: str = "") -> dict:
        """The run's summary; ``stopped``: the refusal that ended it before its last episode."""
        results = self.results
        return {
            "episodes": len(results),
            "successes": sum(r.success for r in results),
            "success_rate": float(np.mean([r.success for r in results])) if results else 0.0,
            "intent_correct": sum(r.intent_correct for r in results if r.success),
            "interrupted": interrupted,
            "policy": node.runner.kind if node is not None else "",
            "published": dict(node.counts.counts) if node is not None else {},
            "answers": dict(node.answers) if node is not None else {},
            "objects_lag_steps": ({str(k): n for k, n in sorted(node.steps.objects_lag_steps.items())}
                                  if node is not None else {}),
            "stale_objects_held": node.steps.stale_objects if node is not None else 0,
            "received_between_bags": ({t: n for t, n in node.recorder.outside.items() if n}
                                      if node is not None and node.recorder is not None else {}),
            **(node.peers.summary() if node is not None else {}),
            "contended_episodes": sum(r.contended for r in results),
            **({"unrecorded_episodes": node.unrecorded} if node is not None and node.unrecorded else {}),
            **({"results_file_error": self.file_error, "results_file_missing": self.missing}
               if self.file_error else {}),
            **({"stopped": stopped} if stopped else {}),
            **({"intra_process": bus.counts()} if bus is not None else {}),
            "results": [r.as_dict() for r in results],
        }

    def close(self) -> None:
        if self.file is not None:
            try:
                self.file.close()
            except OSError:
                pass
            self.file = None


def compose_graph(params_file: str | None) -> list:
    """``--composed``: the graph's sim, osc and decoder nodes, built in this process by the graph
    composition the bringup package registers in the ament index (``tog_ros.composition``), with
    its parameters (``params_file``, default tog_bringup's config/graph.yaml) on sim time, which
    this process's policy node does not use (it copies the stamps it answers)."""
    from pathlib import Path

    from rclpy.exceptions import ParameterException

    from tog_policy.nodes.refusal import SetupError
    from tog_ros.composition import CompositionError, registered_composition

    path = Path(params_file) if params_file else None
    if path is not None and not path.is_file():
        raise SetupError(f"--params-file {path} does not exist")
    try:
        composed_graph = registered_composition()
    except CompositionError as exc:
        raise SetupError(str(exc)) from exc
    try:
        return composed_graph(path)
    except (ValueError, OSError, ParameterException) as exc:
        raise SetupError(f"cannot start the composed graph: {exc}") from exc


def _spin_action(node):
    """The spin thread of the Grasp action's node, started as soon as the node is built: the
    action server is on the graph from then on, so a goal that comes while the policy configures
    is answered (rejected, the reason logged: ``GraspNode.not_serving``) instead of waiting unread
    until the start-up ends. A goal's execute blocks, so the action's node spins on a
    multi-threaded executor of two threads (a cancel needs the second)."""
    from tog_ros.executors import SpinThread, make_executor

    action_executor = make_executor("multi", num_threads=2)
    action_executor.add_node(node.action_node)
    return SpinThread(action_executor, "grasp_action_spin")


def _spin(args, graph: list, node, bus) -> list:
    """Spin threads for the policy node (and, ``--composed``, the graph's nodes).

    One executor thread for the nodes answering states (``--executor``, default events: 25-40%
    less of this process's CPU per control step than single, bench_lockstep --grasp-executor,
    loaded machine); rclpy's MultiThreadedExecutor busy-spins on this node's traffic (measured: 90%
    CPU, episodes 10x slower). Blocking work (episodes, Grasp goals) runs on other threads and
    waits on events the callbacks set."""
    from tog_ros.executors import GRASP_DEFAULT_EXECUTOR, SpinThread, make_executor

    executor = make_executor(args.executor or GRASP_DEFAULT_EXECUTOR)
    for each in (*graph, node):
        executor.add_node(each)
    return [SpinThread(executor, "grasp_spin", bus)]


def _run(args, node, stream: ResultStream, bus) -> int:
    """Serve Grasp goals (``--serve``), or run the episodes and emit the summary; the exit code."""
    from tog_policy.nodes.refusal import SetupError

    try:
        if args.serve:
            node.serve()
            return 0
        results = node.run_episodes(on_result=stream.add)
    except SetupError as exc:
        if stream.results:  # refused mid-run: the summary of the episodes that ran, then why it stopped
            stream.emit(json.dumps(stream.summary(node, interrupted=False, bus=bus, stopped=str(exc))))
        _error(exc)
        return exc.exit_code
    stream.emit(json.dumps(stream.summary(node, interrupted=False, bus=bus)))
    return 0 if results and all(r.success for r in results) else 1


def _shut_down(node, spinners: list, graph: list, stream: ResultStream) -> None:
    """Order matters: end the episode a Grasp goal may be running, stop and join the spin threads,
    and only then destroy the nodes (a thread still in rclpy's wait aborts the process at exit:
    "terminate called without an active exception", exit code 134)."""
    import rclpy

    if node is not None:
        node.stop()
    for spinner in spinners:
        spinner.stop()
    if node is not None:
        node.shutdown_recording()
        node.destroy_node()
    for each in graph:
        each.destroy_node()
    rclpy.try_shutdown()
    stream.close()
    if stream.file_error:  # said when it happened, and again last: the file is not the whole run
        _error(f"{stream.file_error}: {stream.missing} line(s) of this run are not in it")


def main(argv: list[str] | None = None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        stream = ResultStream(args.results)
    except OSError as exc:
        _error(f"cannot append to --results {args.results}: {exc.strerror or exc}")
        return 2
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException

        from tog_policy.nodes.grasp_node import GraspNode
        from tog_policy.nodes.refusal import SetupError
        from tog_ros.lifecycle import start
    except ImportError as exc:
        _quiet_if_interrupted(exc)
    if _SIGINT_WHILE_LOADING:  # a library's import swallowed the exit (a broad except): honour the Ctrl-C now
        return 130

    node = bus = None
    initialised = False
    graph: list = []  # --composed: the graph's nodes in this process
    spinners: list = []
    signal.signal(signal.SIGINT, signal.default_int_handler)  # rclpy chains to it: KeyboardInterrupt
    try:
        rclpy.init(args=[sys.argv[0], *ros_args])  # inside: a Ctrl-C during it is an interrupt like any other
        initialised = True
        try:
            if args.composed:  # the bus first: nodes built after it publish and subscribe on it
                from tog_ros import intra

                bus = None if args.no_intra_process else intra.enable()
                graph = compose_graph(args.params_file)
            node = GraspNode(args)
            spinners.append(_spin_action(node))
            if node.autostart or not args.serve:
                start(node)  # configure (the checkpoint loads, or SetupError says why), activate
        except SetupError as exc:
            _error(exc)
            return exc.exit_code
        spinners += _spin(args, graph, node, bus)
        return _run(args, node, stream, bus)
    except (KeyboardInterrupt, ExternalShutdownException):
        return _interrupted(args, node, stream, bus)
    except Exception:
        # A Ctrl-C while a node is built: rclpy's handler shuts the context down first, and creating
        # the node's next publisher raises RCLError ("context is invalid") instead of the interrupt.
        if not (initialised and not rclpy.ok()):
            raise
        return _interrupted(args, node, stream, bus)
    finally:
        _shut_down(node, spinners, graph, stream)


def _interrupted(args, node, stream: ResultStream, bus) -> int:
    """The exit code of a Ctrl-C (or an external shutdown): serving ends with 0; interrupted
    episodes emit their summary and report 130."""
    if not args.serve and node is not None and node.configured:
        stream.emit(json.dumps(stream.summary(node, interrupted=True, bus=bus)))
    return 0 if args.serve else 130


if __name__ == "__main__":
    sys.exit(main())
