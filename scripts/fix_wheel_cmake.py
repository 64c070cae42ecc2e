"""Rewrite the build-machine include paths baked into the ROS wheels' exported CMake files.

The ros-jazzy-* wheels on PyPI export ``*__rosidl_generator_pyExport.cmake`` files that name
the wheel build machine's Python and numpy include directories. colcon-building an interface
package (tog_msgs) against them fails until those paths point at this venv's. Idempotent:
files already fixed are left untouched. Run with the venv's python.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

# The wheel build machine's paths: /opt/python/cp311-cp311/include/python3.11 and
# /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include
PYTHON_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
NUMPY_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include")


def fix(prefix: Path) -> int:
    """Rewrite every exported .cmake file under ``prefix/share``; return how many changed."""
    python_include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()
    changed = 0
    for path in sorted((prefix / "share").glob("*/cmake/*.cmake")):
        text = path.read_text()
        if "/opt/python/" not in text:
            continue
        new = NUMPY_INCLUDE.sub(numpy_include, text)
        new = PYTHON_INCLUDE.sub(python_include, new)
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


def main() -> int:
    prefix = Path(sys.prefix)
    changed = fix(prefix)
    left = [p for p in (prefix / "share").glob("*/cmake/*.cmake") if "/opt/python/" in p.read_text()]
    if left:
        print(f"fix_wheel_cmake: paths still unfixed in {len(left)} files, e.g. {left[0]}", file=sys.stderr)
        return 1
    print(f"fix_wheel_cmake: rewrote {changed} CMake files under {prefix / 'share'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
