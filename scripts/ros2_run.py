"""A minimal ``ros2`` command for machines without ros2cli: only ``ros2 run`` is provided.

``ros2 run <package> <executable> [args...]`` resolves the executable exactly as ros2run
does: the package prefix from the ament index (ament_index_python.get_package_prefix), then
the executable file ``<prefix>/lib/<package>/<executable>``. The executable then replaces
this process (exec), so arguments, signals (Ctrl-C, SIGTERM) and the exit code pass through
unchanged. Like ros2cli, an unknown package or executable prints a message and exits 1.

Installed into the venv's bin/ by ``make setup`` only where no real ros2cli exists; with a
ROS 2 Jazzy install, the full CLI (``ros2 topic``, ``ros2 bag``, ...) comes from there.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys

USAGE = "usage: ros2 run [-h] [--prefix PREFIX] package_name executable_name [argv ...]"
ONLY_RUN = (
    "ros2: only 'ros2 run' is provided here (tog's stand-in for ros2cli, which has no PyPI wheel).\n"
    "The full ROS 2 command line (topic, node, bag, ...) comes with a ROS 2 Jazzy install."
)


def find_executable(package: str, executable: str) -> str:
    """Path of ``executable`` in ``package``'s lib dir; RuntimeError with ros2run's messages."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise RuntimeError(f"Package '{package}' not found") from None
    base = os.path.join(prefix, "lib", package)
    path = os.path.join(base, executable)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise RuntimeError("No executable found")
    return path


def list_executables(package: str) -> list[str]:
    """Executable names of a package (for the error hint)."""
    from ament_index_python.packages import get_package_prefix

    base = os.path.join(get_package_prefix(package), "lib", package)
    if not os.path.isdir(base):
        return []
    return sorted(n for n in os.listdir(base) if os.access(os.path.join(base, n), os.X_OK))


def run(argv: list[str]) -> int:
    """``ros2 run``: exec the executable; returns only on error."""
    parser = argparse.ArgumentParser(prog="ros2 run", description="Run a package specific executable")
    parser.add_argument("--prefix", help="Prefix command, which should go before the executable")
    parser.add_argument("package_name")
    parser.add_argument("executable_name")
    parser.add_argument("argv", nargs=argparse.REMAINDER, help="Pass arbitrary arguments to the executable")
    args = parser.parse_args(argv)
    try:
        path = find_executable(args.package_name, args.executable_name)
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        if str(exc) == "No executable found":
            names = list_executables(args.package_name)
            if names:
                print(f"executables of {args.package_name}: {', '.join(names)}", file=sys.stderr)
        return 1
    cmd = ([*shlex.split(args.prefix)] if args.prefix else []) + [path, *args.argv]
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvp(cmd[0], cmd)
    except OSError as exc:
        print(f"ros2 run: cannot execute {cmd[0]}: {exc}", file=sys.stderr)
        return 1
    return 1  # not reached


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        print(ONLY_RUN)
        return 0 if argv else 2
    if argv[0] != "run":
        print(f"ros2: '{argv[0]}' is not available.", file=sys.stderr)
        print(ONLY_RUN, file=sys.stderr)
        return 2
    return run(argv[1:])


if __name__ == "__main__":
    sys.exit(main())
