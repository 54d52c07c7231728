#!/usr/bin/env bash
# The README's test command: fetches the pinned BlazePose models once (the
# pose tests run them), then runs every test of the workspace. Extra
# arguments go to `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-models.sh
cargo test --workspace "$@"
