"""``ros2 run tog_bringup bringup``: start the graph's sim, osc and decoder nodes.

Each node runs as its own process (default; a crash or kill of one leaves the others
running, and bringup restarts it after ``--respawn-delay`` seconds), or all three composed in
one process on one executor (``--composed``; ``--executor events|single|multi``), a message between
them handed over in the process where no other process listens (``tog_ros.intra``;
``--no-intra-process``: through DDS). Every node gets the parameters
YAML (``--params-file``, default this package's ``config/graph.yaml``) and ``use_sim_time``.
``--serve INTENT`` also starts the grasp policy serving the Grasp action (``ros2 run tog_policy
grasp --serve --intention INTENT``), restarted like the others; ``--foxglove`` the Foxglove
WebSocket server (``tog_sim foxglove``); ``--viewer`` opens MuJoCo's viewer on the sim.
Ctrl-C or SIGTERM stops every node (SIGTERM to each) and exits 0 (no traceback).

The sim, osc, decoder and serving policy are managed (lifecycle) nodes (``tog_ros.lifecycle``):
each drives itself to active at start-up, or with ``--no-autostart`` stays unconfigured for an
external lifecycle manager (``<node>/change_state``; a respawned node starts unconfigured again).

On a ROS 2 install with launch_ros, ``ros2 launch tog_bringup tog.launch.py`` starts the same
nodes with the same parameters (``launch/tog.launch.py``).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tog_bringup.composition import default_params_file
from tog_sim.constants import INTENTS

NODES = (("tog_sim", "sim"), ("tog_sim", "osc"), ("tog_synergy", "decoder"))
"""(package, executable) of every graph node, in start order."""
POLICY = ("tog_policy", "grasp")
FOXGLOVE = ("tog_sim", "foxglove")
"""The optional Foxglove WebSocket server (``--foxglove``)."""


def executable(package: str, name: str) -> str:
    """The installed executable, found as ``ros2 run`` finds it (ament index, lib/<pkg>/<exe>)."""
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix(package), "lib", package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path} not found: build the workspace (make setup)")
    return path


def ros_args(params_file: Path, extra: list[str]) -> list[str]:
    return ["--ros-args", "--params-file", str(params_file), "-p", "use_sim_time:=true", *extra]


def run_processes(params_file: Path, respawn_delay_s: float, extra: list[str], serve: str | None = None,
                  foxglove: bool = False, autostart: bool = True) -> int:
    """Start each node as a child process; restart any that dies until we are told to stop."""
    stopping = False

    def stop(_signum, _frame):
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    argv = {name: [executable(pkg, name), *ros_args(params_file, extra)] for pkg, name in NODES}
    if serve is not None:  # no use_sim_time: the policy copies the stamp of each state it answers
        argv[POLICY[1]] = [executable(*POLICY), "--serve", "--intention", serve,
                           *(() if autostart else ("--no-autostart",))]
    if foxglove:
        argv[FOXGLOVE[1]] = [executable(*FOXGLOVE), *ros_args(params_file, extra)]
    # Children get their own session: a terminal's Ctrl-C reaches only bringup, which stops them
    # with SIGTERM (a child still importing then ends quietly instead of printing a traceback).
    children = {name: subprocess.Popen(cmd, start_new_session=True) for name, cmd in argv.items()}
    died_at: dict[str, float] = {}
    print(f"bringup: started {', '.join(f'{n} (pid {p.pid})' for n, p in children.items())}", flush=True)
    while not stopping:
        time.sleep(0.1)
        for name, proc in children.items():
            if proc.poll() is None:
                continue
            if name not in died_at:
                died_at[name] = time.monotonic()
                print(f"bringup: {name} exited with {proc.returncode}; restarting in {respawn_delay_s} s", flush=True)
            elif respawn_delay_s >= 0 and time.monotonic() - died_at[name] >= respawn_delay_s and not stopping:
                children[name] = subprocess.Popen(argv[name], start_new_session=True)
                del died_at[name]
                print(f"bringup: restarted {name} (pid {children[name].pid})", flush=True)
    for proc in children.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 10.0
    for proc in children.values():
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    print("bringup: all nodes stopped", flush=True)
    return 0


def run_composed(params_file: Path, extra: list[str], foxglove: bool = False, executor_name: str | None = None,
                 intra_process: bool = True) -> int:
    """All nodes in this process on one executor (``--executor``, default tog_ros.executors.DEFAULT_EXECUTOR),
    with intra-process delivery between them (``tog_ros.intra``) unless ``intra_process`` is off."""
    import rclpy

    from tog_bringup.composition import graph_nodes
    from tog_ros import intra
    from tog_ros.executors import DEFAULT_EXECUTOR, make_executor, spin_until_shutdown

    executor_name = executor_name or DEFAULT_EXECUTOR
    rclpy.init(args=[sys.argv[0], *ros_args(params_file, extra)])
    bus = intra.enable() if intra_process else None
    nodes = []
    try:
        nodes = graph_nodes()
        if foxglove:
            from tog_sim.nodes.foxglove import FoxgloveNode

            nodes.append(FoxgloveNode())
        executor = make_executor(executor_name, num_threads=4)
        for node in nodes:
            executor.add_node(node)
        print(f"bringup: composed sim, osc, decoder in one process ({executor_name} executor"
              f"{', intra-process delivery' if bus is not None else ''})", flush=True)
        spin_until_shutdown(executor, bus)
    except KeyboardInterrupt:  # during the nodes' construction
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run tog_bringup bringup", description=__doc__.splitlines()[0])
    parser.add_argument("--params-file", type=Path, default=None,
                        help="ROS parameters YAML (default: share/tog_bringup/config/graph.yaml)")
    parser.add_argument("--composed", action="store_true", help="one process, one executor for all nodes")
    parser.add_argument("--executor", choices=("events", "single", "multi"), default=None,
                        help="executor of the graph's nodes (composed: the one executor; processes: "
                             "-p executor:=NAME for each node); default: tog_ros.executors.DEFAULT_EXECUTOR")
    parser.add_argument("--no-intra-process", action="store_true",
                        help="composed: every message through DDS, also between the composed nodes (default: "
                             "handed over in the process where no one else listens; tog_ros.intra)")
    parser.add_argument("--respawn-delay", type=float, default=1.0,
                        help="seconds before a dead node is restarted (negative: never)")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="extra parameter for every node (NODE:NAME:=VALUE for one node); it wins over the params file, "
                             "node sections included (-p mode:=realtime overrides the file's sim: mode: lockstep)")
    parser.add_argument("--serve", choices=INTENTS, default=None, metavar="INTENT",
                        help="also start the grasp policy serving /grasp with this default intent (use, handoff)")
    parser.add_argument("--no-autostart", action="store_true",
                        help="leave the managed nodes (sim, osc, decoder, the serving policy) unconfigured for an "
                             "external lifecycle manager (default: each drives itself to active)")
    parser.add_argument("--viewer", action="store_true",
                        help="open MuJoCo's passive viewer on the sim (sim:viewer:=true; needs a display)")
    parser.add_argument("--foxglove", action="store_true",
                        help="also start the Foxglove WebSocket server (ros2 run tog_sim foxglove; ws://localhost:8765)")
    args = parser.parse_args(argv)
    params_file = args.params_file or default_params_file()
    if not params_file.is_file():
        parser.error(f"parameters file {params_file} does not exist")
    if not math.isfinite(args.respawn_delay):
        parser.error("--respawn-delay must be a finite number of seconds")
    if args.composed and args.serve:
        parser.error("--serve runs the policy as its own process: leave out --composed")
    extra = [x for p in args.param for x in ("-p", p)] + (["-p", "sim:viewer:=true"] if args.viewer else [])
    if args.no_autostart:
        extra += ["-p", "autostart:=false"]
    if args.composed:
        return run_composed(params_file, extra, args.foxglove, args.executor, not args.no_intra_process)
    if args.executor:
        extra += ["-p", f"executor:={args.executor}"]
    return run_processes(params_file, args.respawn_delay, extra, args.serve, args.foxglove, not args.no_autostart)


if __name__ == "__main__":
    sys.exit(main())
