#!/usr/bin/env bash
# Install tog's minimal `ros2` (only `ros2 run`) into the venv, unless a real ros2cli exists.
# Usage: scripts/install_ros2_shim.sh VENV
set -euo pipefail
venv=$1
target="$venv/bin/ros2"
if "$venv/bin/python" -c "import ros2cli" 2>/dev/null; then
  echo "ros2 shim: ros2cli is importable in $venv; not installing the shim"; exit 0
fi
existing=$(command -v ros2 || true)
if [ -n "$existing" ] && [ "$existing" != "$target" ]; then
  echo "ros2 shim: a ros2 command exists at $existing; not installing the shim"; exit 0
fi
tmp="$target.tmp.$$"
{ echo "#!$venv/bin/python"; cat "$(dirname "$0")/ros2_run.py"; } > "$tmp"
chmod 755 "$tmp"
if [ -f "$target" ] && cmp -s "$tmp" "$target"; then rm -f "$tmp"; else mv "$tmp" "$target"; echo "ros2 shim: installed $target"; fi
