"""The graph's sim, osc and decoder nodes built in one process: the composed bringup's
(``bringup --composed``) and the grasp CLI's (``grasp --composed``, the policy beside them).

The package floors (tests/test_package_directions.py) put this here, the lowest package that sees
all three nodes' packages: tog_bringup imports it, and the grasp CLI uses it without importing
tog_bringup (it only reads that package's installed ``config/graph.yaml`` through the ament index).
"""

from __future__ import annotations

from pathlib import Path


def graph_nodes(cli_args: list[str] | None = None) -> list:
    """The graph's sim, osc and decoder nodes, built in this process (``cli_args``: ROS arguments of
    these nodes only, e.g. the parameters file and ``use_sim_time``; None: the process's own).
    Enable an intra-process bus (``tog_sim.nodes.intra.enable``) before, for them to use it; a
    use_sim_time node's /clock goes on it too."""
    from tog_sim.nodes import intra
    from tog_sim.nodes.osc import OSCNode
    from tog_sim.nodes.sim import SimNode
    from tog_synergy.nodes.decoder import SynergyDecoderNode

    kwargs = {} if cli_args is None else {"cli_args": cli_args}
    nodes = []
    try:
        for make in (SimNode, OSCNode, SynergyDecoderNode):
            nodes.append(make(**kwargs))
            intra.attach_time_source(nodes[-1])
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


def default_params_file() -> Path:
    """tog_bringup's installed ``config/graph.yaml`` (share/tog_bringup/config), found as ``ros2
    run`` finds packages; FileNotFoundError saying what to do when it is not installed."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory("tog_bringup")) / "config" / "graph.yaml"
    except PackageNotFoundError as exc:
        raise FileNotFoundError("the graph's parameters (tog_bringup's config/graph.yaml) are not installed: "
                                "build the workspace (make setup) or pass --params-file") from exc
