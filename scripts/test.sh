#!/usr/bin/env bash
# The README's test command: fetches the pinned BlazePose models and ONNX
# Runtime's library once (the pose tests run both backends), then runs every
# test of the workspace, and the pose tests again with the `ort` backend.
# Extra arguments go to both `cargo test` runs.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-models.sh --ort
cargo test --workspace "$@"
cargo test -p deixis-vision --features ort --test blazepose "$@"
