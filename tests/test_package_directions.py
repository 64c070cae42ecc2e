"""The packages' import directions, read from the source (ast), not by importing anything.

The house's floors, bottom up: tog_ros (the rclpy plumbing), tog_sim (the ROS-free core and its
nodes), tog_synergy, tog_policy, then tog_bringup (which starts them all) and training (the
trainer, no ROS; nothing in ros2_ws imports it). A package may import only from the floors below
it; the trainer never reaches rclpy, directly or through our modules; and no two of our modules
import each other, however far round. Imports inside functions count: they are the same
dependency, only later. Imports under ``if TYPE_CHECKING:`` count too: they never run, but they
tie one module's interface to the other's just the same (so the cycle check holds for them
none listed in ``TYPE_ONLY_CYCLES``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from rosutil import REPO

SRC = REPO / "ros2_ws" / "src"
FORBIDDEN = {
    "tog_sim": ("tog_synergy", "tog_policy", "tog_bringup", "training"),
    "tog_synergy": ("tog_policy", "tog_bringup", "training"),
    "tog_policy": ("tog_bringup", "training"),
    "tog_bringup": ("training",),
    "training": ("tog_bringup",),
}
"""package -> the packages it must not import."""


def _module_files() -> dict[str, Path]:
    """Every module of ours: dotted name -> file."""
    roots = [SRC / pkg for pkg in ("tog_ros", "tog_sim", "tog_synergy", "tog_policy", "tog_bringup")] + [REPO]
    out = {}
    for root in roots:
        top = "training" if root == REPO else root.name
        for path in sorted((root / top).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _module_files()


def _imports(module: str, path: Path, type_checking: bool = True) -> set[str]:
    """Absolute names every import statement of ``module`` names (relative ones resolved); those
    under ``if TYPE_CHECKING:`` too unless ``type_checking`` is False."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    tree = ast.parse(path.read_text(), str(path))
    for block in ast.walk(tree):
        if not type_checking and isinstance(block, ast.If) and ast.unparse(block.test) in (
                "TYPE_CHECKING", "typing.TYPE_CHECKING"):
            block.body = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                base_name = ".".join(base + ([node.module] if node.module else []))
            else:
                base_name = node.module or ""
            names.add(base_name)
            # ``from pkg import module`` names a module; ``from module import function`` does not
            names.update(f"{base_name}.{alias.name}" for alias in node.names
                         if f"{base_name}.{alias.name}" in MODULES)
    return names


IMPORTS = {module: _imports(module, path) for module, path in MODULES.items()}


def _ours(name: str) -> str | None:
    """The module of ours that an imported name loads (its longest known prefix), if any."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in MODULES:
            return ".".join(parts[:k])
    return None


def _graph(imports: dict[str, set[str]]) -> dict[str, set[str]]:
    return {m: {o for n in names if (o := _ours(n)) is not None and o != m} for m, names in imports.items()}


GRAPH = _graph(IMPORTS)
"""module -> the modules of ours it imports, type-only imports included."""
RUNTIME_GRAPH = _graph({module: _imports(module, path, type_checking=False) for module, path in MODULES.items()})
"""The same without the imports under ``if TYPE_CHECKING:``."""
TYPE_ONLY_CYCLES: list[list[str]] = []
"""Cycles that only type-only imports close (none: a new one fails the test)."""


def test_the_scan_sees_the_whole_house(tmp_path):
    """Guards the test itself: it reads every package, and it sees the imports it must."""
    tops = {m.split(".")[0] for m in MODULES}
    assert tops == {"tog_ros", "tog_sim", "tog_synergy", "tog_policy", "tog_bringup", "training"}
    assert len(MODULES) > 60, len(MODULES)
    assert "rclpy" in {n.split(".")[0] for n in IMPORTS["tog_ros.common"]}
    assert "tog_sim.nodes.sim" in GRAPH["tog_bringup.composition"]  # an import inside a function
    assert "tog_bringup.composition" in GRAPH["tog_bringup.bringup"]
    hinted = tmp_path / "hinted.py"
    hinted.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from training.ppo import Trainer\n")
    assert "training.ppo" in _imports("training.hinted", hinted)
    assert "training.ppo" not in _imports("training.hinted", hinted, type_checking=False)


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_only_from_the_floors_below(package):
    offences = [f"{m} ({MODULES[m].relative_to(REPO)}) imports {n}"
                for m, names in sorted(IMPORTS.items()) if m.split(".")[0] == package
                for n in sorted(names) if n.split(".")[0] in FORBIDDEN[package]]
    assert not offences, "\n".join(offences)


def test_the_trainer_never_reaches_rclpy():
    """Nothing under training/ imports rclpy, by itself or through any module of ours it imports."""
    offences = []
    for start in sorted(m for m in MODULES if m.split(".")[0] == "training"):
        seen, path_to = {start}, {start: [start]}
        queue = [start]
        while queue:
            m = queue.pop(0)
            if any(n.split(".")[0] == "rclpy" for n in IMPORTS[m]):
                offences.append(" -> ".join(path_to[m] + ["rclpy"]))
                break
            for o in sorted(GRAPH[m] - seen):
                seen.add(o)
                path_to[o] = path_to[m] + [o]
                queue.append(o)
    assert not offences, "\n".join(offences)


def _cycles(graph: dict[str, set[str]] | None = None) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan) of ``graph`` (GRAPH), each sorted."""
    graph = GRAPH if graph is None else graph
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles_among_our_modules():
    cycles = _cycles(RUNTIME_GRAPH)
    assert not cycles, "modules that import each other: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_import_cycles_even_through_type_only_imports():
    """Counting the imports under TYPE_CHECKING, the only cycles are those of TYPE_ONLY_CYCLES, none
    in training/: the imitation and the run directory serve the trainer without importing it."""
    cycles = _cycles(GRAPH)
    assert sorted(cycles) == sorted(TYPE_ONLY_CYCLES), (
        "modules that import each other (type-only imports counted): "
        + "; ".join(" <-> ".join(c) for c in cycles if c not in TYPE_ONLY_CYCLES)
        + " | listed but gone: " + "; ".join(" <-> ".join(c) for c in TYPE_ONLY_CYCLES if c not in cycles))
    assert "training.ppo" not in GRAPH["training.imitation"] and "training.ppo" not in GRAPH["training.run_dir"]


def test_the_cycle_finder_finds_a_cycle():
    """The cycle check can fail: two modules importing each other are one component."""
    saved = dict(GRAPH)
    try:
        GRAPH["tog_sim.constants"] = GRAPH["tog_sim.constants"] | {"tog_sim.objects"}
        GRAPH["tog_sim.objects"] = GRAPH["tog_sim.objects"] | {"tog_sim.constants"}
        assert ["tog_sim.constants", "tog_sim.objects"] in _cycles()
    finally:
        GRAPH.clear()
        GRAPH.update(saved)


# ---------------------------------------------------------------- node classes
NODE_FILES = sorted([*SRC.glob("*/*/nodes/*.py"), SRC / "tog_policy" / "tog_policy" / "client.py",
                     *SRC.glob("tog_bringup/tog_bringup/*.py")])


def _attributes_outside_init(path: Path) -> list[str]:
    """``Class.attr (method)`` for every ``self.attr = ...`` in a method that ``__init__`` never assigns."""
    out = []
    for cls in (n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.ClassDef)):
        in_init, elsewhere = set(), {}
        for fn in (n for n in cls.body if isinstance(n, ast.FunctionDef)):
            for node in ast.walk(fn):
                targets = (node.targets if isinstance(node, ast.Assign)
                           else [node.target] if isinstance(node, ast.AnnAssign | ast.AugAssign) else [])
                for target in targets:
                    for e in ast.walk(target):
                        if isinstance(e, ast.Attribute) and isinstance(e.value, ast.Name) and e.value.id == "self":
                            if fn.name == "__init__":
                                in_init.add(e.attr)
                            else:
                                elsewhere.setdefault(e.attr, fn.name)
        out += [f"{cls.name}.{a} ({m})" for a, m in sorted(elsewhere.items()) if a not in in_init]
    return out


def test_node_attributes_are_created_in_init():
    """Every attribute of a node (and of the action client) exists from ``__init__`` on: none
    appears later in a method, none is probed for with getattr."""
    assert len(NODE_FILES) >= 8, NODE_FILES
    offences = [f"{p.relative_to(REPO)}: {a}" for p in NODE_FILES for a in _attributes_outside_init(p)]
    offences += [f"{p.relative_to(REPO)}:{k + 1}: getattr(self, ...)" for p in NODE_FILES
                 for k, line in enumerate(p.read_text().splitlines()) if "getattr(self," in line]
    assert not offences, "\n".join(offences)


def test_the_attribute_check_finds_a_late_attribute(tmp_path):
    path = tmp_path / "late_attribute.py"
    path.write_text("class Node:\n    def __init__(self):\n        self.a = 1\n\n"
                    "    def later(self):\n        self.a = 2\n        self.b = 3\n")
    assert _attributes_outside_init(path) == ["Node.b (later)"]


# ---------------------------------------------------------------- tog_ros, the plumbing below the nodes
ROS_PLUMBING = "tog_ros"
NODE_PACKAGES = ("tog_sim", "tog_synergy", "tog_policy")


def test_the_ros_plumbing_imports_no_tog_package_but_tog_msgs():
    """tog_ros sits below every node package: it takes topics, configs and nodes from its callers."""
    ours = {"tog_sim", "tog_synergy", "tog_policy", "tog_bringup", "training"}
    offences = [f"{m} ({MODULES[m].relative_to(REPO)}) imports {n}"
                for m, names in sorted(IMPORTS.items()) if m.split(".")[0] == ROS_PLUMBING
                for n in sorted(names) if n.split(".")[0] in ours]
    assert not offences, "\n".join(offences)


def test_the_node_packages_share_the_plumbing_of_tog_ros():
    """Each node package's nodes import tog_ros, and none reaches another package's nodes for it."""
    for package in NODE_PACKAGES:
        importers = {m for m, deps in GRAPH.items() if m.startswith(f"{package}.") and any(
            d.split(".")[0] == ROS_PLUMBING for d in deps)}
        assert importers, f"no module of {package} imports {ROS_PLUMBING}"
    offences = [f"{m} imports {d}" for m, deps in sorted(GRAPH.items()) for d in sorted(deps)
                if d.split(".")[0] in NODE_PACKAGES and ".nodes" in d and d.split(".")[0] != m.split(".")[0]
                and m.split(".")[0] != "tog_bringup"]
    assert not offences, "\n".join(offences)


def test_the_policy_does_not_import_the_batched_env():
    """tog_policy reads the env's configuration (tog_sim.env_config), never the env itself."""
    offences = [f"{m} ({MODULES[m].relative_to(REPO)})" for m, deps in sorted(GRAPH.items())
                if m.split(".")[0] == "tog_policy" and "tog_sim.env" in deps]
    assert not offences, "tog_policy modules importing tog_sim.env: " + ", ".join(offences)
