#!/usr/bin/env bash
# The README's test command: fetches the pinned BlazePose models and ONNX
# Runtime's library once, then runs every test of the workspace, built with
# the optional `ort` backend so that the pose tests run on both backends (one
# build: the feature is on for the whole workspace). Extra arguments go to
# `cargo test`. scripts/test-deps.sh installs the Python peers of the live
# tests (the MAVLink autopilot stand-in).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-models.sh --ort
scripts/test-deps.sh
cargo test --workspace --features deixis-vision/ort "$@"
