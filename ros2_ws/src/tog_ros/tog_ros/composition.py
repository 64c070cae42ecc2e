"""The graph composition a package registers in the ament index, found without importing that package.

A package that knows every node of the graph (tog_bringup) registers a function that builds them
in the calling process: a file named after the package under the ament index's
``tog_graph_composition`` resource type, holding ``module:function``. A process that runs
beside the graph (``grasp --composed``) looks it up here, as rclcpp_components' containers find
the components other packages register, and imports it by name: it depends on the graph being
installed, not on the package that assembles it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

RESOURCE_TYPE = "tog_graph_composition"
"""The ament index resource type under which a package registers its graph composition."""


class CompositionError(LookupError):
    """No graph composition is registered, more than one is, or the registered one does not load;
    the message says which and what to do."""


def registered_composition(resource_type: str = RESOURCE_TYPE) -> Callable:
    """The one function registered under ``resource_type`` in the ament index, imported."""
    from ament_index_python.resources import get_resource, get_resources

    packages = sorted(get_resources(resource_type))
    if not packages:
        raise CompositionError(f"no package registers a graph composition ({resource_type} in the ament index): "
                               "build the workspace (make setup)")
    if len(packages) > 1:
        raise CompositionError(f"{len(packages)} packages register a graph composition ({resource_type}): "
                               f"{', '.join(packages)}; keep one")
    content, path = get_resource(resource_type, packages[0])
    module_name, _, name = content.strip().partition(":")
    try:
        function = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError) as exc:
        raise CompositionError(f"the graph composition {content.strip()!r} that {packages[0]} registers ({path}) "
                               f"does not load: {exc}") from exc
    if not callable(function):
        raise CompositionError(f"{content.strip()!r}, registered by {packages[0]} ({path}), is not callable")
    return function
