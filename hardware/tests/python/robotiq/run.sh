#!/usr/bin/env bash
# Interop test: PyPI `pyrobotiqur` (the client) against the Robotiq URCap socket of
# `hvs emulate ur --sim` (the server, with the simulator's fingers), on 127.0.0.1.
#
#   bash hardware/tests/python/robotiq/run.sh
#
# Creates the virtual environment if it is missing (HVS_ROBOTIQ_VENV, default
# /tmp/venv-robotiq, with pyrobotiqur==$PYROBOTIQUR_VERSION, default 0.2.2), builds hvs, runs
# the Python test, which starts the emulator itself on free ports.
set -euo pipefail
cd "$(dirname "$0")/../../../.."

source hardware/tests/python/common.sh

venv="${HVS_ROBOTIQ_VENV:-/tmp/venv-robotiq}"
ensure_venv robotiq/run.sh "$venv" "pyrobotiqur==${PYROBOTIQUR_VERSION:-0.2.2}" pyrobotiqur

# The binary `cargo test --workspace --all-features` (.ci/run) builds for its tests: nothing is
# built again. (A `cargo build` resolves features without the dev-dependencies, and rebuilt
# the Rerun SDK's dependencies: minutes in a cold CI run.)
cargo test -q --locked --workspace --all-features --no-run
target_dir=$(cargo_target_dir)

HVS_BIN="$target_dir/debug/hvs" timeout 180 "$venv/bin/python" \
  hardware/tests/python/robotiq/test_robotiq_interop.py
