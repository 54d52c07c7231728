#!/usr/bin/env bash
# What the tests' real peers need, installed once (a second run is quick):
# pymavlink for the autopilot stand-in (scripts/autopilot.py), pinned in
# scripts/requirements-test.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! python3 -c 'import pymavlink, sys; sys.exit(0 if pymavlink.__version__ == "2.4.49" else 1)' 2>/dev/null; then
    python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r scripts/requirements-test.txt
fi
python3 -c 'import pymavlink; print("test peers: pymavlink", pymavlink.__version__)'
