#!/usr/bin/env bash
# Interop test: Eclipse Cyclone DDS's Python binding (PyPI `cyclonedds`) as the ROS 2 peer of
# hvs's RosBase and RosCamera, on 127.0.0.1 only (no multicast, unicast discovery).
#
#   bash hardware/tests/python/dds/run.sh
#
# Creates the virtual environment if it is missing (HVS_DDS_VENV, default /tmp/venv-dds, with
# cyclonedds==$CYCLONEDDS_VERSION, default 11.0.1: a wheel with the C library inside), builds
# the ros2_peer example, and runs the Python test, which starts the example itself (once as a
# base, once as a camera) on ROS domain $HVS_ROS2_DOMAIN (default 77).
set -euo pipefail
cd "$(dirname "$0")/../../../.."

venv="${HVS_DDS_VENV:-/tmp/venv-dds}"
version="${CYCLONEDDS_VERSION:-11.0.1}"
if ! "$venv/bin/python" -c "import cyclonedds.domain" 2>/dev/null; then
  echo "dds/run.sh: creating $venv with cyclonedds==$version"
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "cyclonedds==$version"
fi
echo "dds/run.sh: cyclonedds $("$venv/bin/python" -c 'import importlib.metadata as m; print(m.version("cyclonedds"))')"

cargo build -q --locked -p hvs-hardware --example ros2_peer
target_dir=$(cargo metadata --format-version 1 --no-deps --locked |
  python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')

HVS_ROS2_PEER="$target_dir/debug/examples/ros2_peer" \
  timeout 180 "$venv/bin/python" hardware/tests/python/dds/test_ros2_interop.py
