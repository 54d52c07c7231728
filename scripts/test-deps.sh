#!/usr/bin/env bash
# What the tests' real peers need, installed once (a second run only checks):
# - pymavlink, for the autopilot stand-in scripts/autopilot.py (pip, pinned
#   in scripts/requirements-test.txt), and the MCAP project's reader with
#   its ROS 2 decoder for scripts/read_bag.py (pip, pinned there too);
# - GStreamer with gst-rtsp-server and python3-gi (Debian), for the RTSP
#   server scripts/rtsp_server.py and the RTP/UDP sender gst-launch-1.0;
# - Chromium (Debian) and playwright-core (npm, pinned in
#   scripts/browser/package-lock.json), for the browser at the live view.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! python3 -c 'import pymavlink, mcap, mcap_ros2, sys; sys.exit(0 if (pymavlink.__version__, mcap.__version__) == ("2.4.49", "1.6.0") else 1)' 2>/dev/null; then
    python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r scripts/requirements-test.txt
fi
debs=(gstreamer1.0-tools gstreamer1.0-plugins-base gstreamer1.0-plugins-good gstreamer1.0-plugins-bad
      gir1.2-gst-rtsp-server-1.0 python3-gi chromium)
missing=()
for d in "${debs[@]}"; do
    dpkg-query -W -f='${Status}' "$d" 2>/dev/null | grep -q "install ok installed" || missing+=("$d")
done
if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "test-deps: run as root (or install them): ${missing[*]}" >&2
        exit 1
    fi
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
if [ ! -d scripts/browser/node_modules/playwright-core ]; then
    (cd scripts/browser && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
fi
python3 -c 'import pymavlink, mcap; print("test peers: pymavlink", pymavlink.__version__, "and mcap", mcap.__version__)'
/usr/bin/python3 -c 'import gi; gi.require_version("GstRtsp", "1.0"); gi.require_version("GstRtspServer", "1.0"); from gi.repository import GstRtsp, GstRtspServer; print("test peers: gst-rtsp-server")'
gst-launch-1.0 --version >/dev/null && echo "test peers: gst-launch-1.0"
/usr/bin/chromium --version >/dev/null 2>&1 && echo "test peers: chromium, playwright-core"
