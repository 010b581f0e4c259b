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

source hardware/tests/python/common.sh

venv="${HVS_DDS_VENV:-/tmp/venv-dds}"
ensure_venv dds/run.sh "$venv" "cyclonedds==${CYCLONEDDS_VERSION:-11.0.1}" cyclonedds.domain

# The same features as `cargo test --workspace --all-features` (.ci/run), which builds the
# examples already: nothing is built again.
cargo build -q --locked --workspace --all-features --examples
target_dir=$(cargo_target_dir)

HVS_ROS2_PEER="$target_dir/debug/examples/ros2_peer" \
  timeout 180 "$venv/bin/python" hardware/tests/python/dds/test_ros2_interop.py
