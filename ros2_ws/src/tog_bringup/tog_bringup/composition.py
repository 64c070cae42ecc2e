"""The graph's sim, osc and decoder nodes built in one process: the composed bringup's
(``bringup --composed``) and the grasp CLI's (``grasp --composed``, the policy beside them).

This package is the one that knows every node, so the list lives here. The grasp CLI may not
import it (it sits below); it finds ``composed_graph`` through the ament index instead, where
setup.py registers it (``tog_ros.composition``: the resource ``tog_graph_composition``).
"""

from __future__ import annotations

from pathlib import Path


def graph_nodes(cli_args: list[str] | None = None) -> list:
    """The graph's sim, osc and decoder nodes, built in this process (``cli_args``: ROS arguments of
    these nodes only, e.g. the parameters file and ``use_sim_time``; None: the process's own),
    each driven to active unless its ``autostart`` parameter is false (``tog_ros.lifecycle``).
    Enable an intra-process bus (``tog_ros.intra.enable``) before, for them to use it; a
    use_sim_time node's /clock goes on it too."""
    from tog_ros import intra
    from tog_ros.lifecycle import autostart
    from tog_sim.nodes.osc import OSCNode
    from tog_sim.nodes.sim import SimNode
    from tog_synergy.nodes.decoder import SynergyDecoderNode

    kwargs = {} if cli_args is None else {"cli_args": cli_args}
    nodes = []
    try:
        for make in (SimNode, OSCNode, SynergyDecoderNode):
            nodes.append(make(**kwargs))
            intra.attach_time_source(nodes[-1])
            autostart(nodes[-1])
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


def composed_graph(params_file: Path | None = None) -> list:
    """The graph's nodes for a process that runs beside them (``grasp --composed``): built with the
    bringup's parameters (``params_file``, default ``default_params_file()``) on sim time, which
    that process's own nodes need not use. Raises what the nodes' construction or configure raises
    on bad parameters (ValueError, OSError, rclpy's ParameterException)."""
    path = params_file if params_file is not None else default_params_file()
    return graph_nodes(["--ros-args", "--params-file", str(path), "-p", "use_sim_time:=true"])


def default_params_file() -> Path:
    """This package's installed ``config/graph.yaml`` (share/tog_bringup/config), found as ``ros2
    run`` finds packages; FileNotFoundError saying what to do when it is not installed."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory("tog_bringup")) / "config" / "graph.yaml"
    except PackageNotFoundError as exc:
        raise FileNotFoundError("the graph's parameters (tog_bringup's config/graph.yaml) are not installed: "
                                "build the workspace (make setup) or pass --params-file") from exc
