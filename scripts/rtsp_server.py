#!/usr/bin/python3
"""An RTSP server for the tests of `deixis live`: serves an MP4's H.264
track (no re-encoding) at rtsp://127.0.0.1:PORT/flight through GStreamer's
gst-rtsp-server (Debian: gir1.2-gst-rtsp-server-1.0, python3-gi,
gstreamer1.0-plugins-good and -bad; installed by scripts/test-deps.sh), paced
at the video's own frame rate. Ends by itself after --timeout-s, or on
SIGTERM / SIGINT. Debian's python3, where python3-gi lives.

With --once it serves one session, as a camera whose video has ended: a
client that asks for the video after the first is refused. Without it a
client that comes back (after the video ended, or after a cut) may be served
the video again from its start, and a live client would see it as the
stream coming back.

    /usr/bin/python3 scripts/rtsp_server.py --port 8554 --video flight.mp4
"""

import argparse
import os
import signal
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtsp", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtsp, GstRtspServer  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--video", required=True)
    ap.add_argument("--timeout-s", type=float, default=120.0)
    ap.add_argument("--once", action="store_true",
                    help="serve one session; later clients are disconnected")
    a = ap.parse_args()
    if not os.path.isfile(a.video):
        sys.exit("rtsp_server: no such video: " + a.video)
    Gst.init(None)
    server = GstRtspServer.RTSPServer()
    server.set_address("127.0.0.1")
    server.set_service(str(a.port))
    factory = GstRtspServer.RTSPMediaFactory()
    path = a.video.replace("\\", "\\\\").replace('"', '\\"')
    factory.set_launch(
        '( filesrc location="%s" ! qtdemux ! h264parse ! '
        "rtph264pay name=pay0 pt=96 config-interval=1 )" % path)
    factory.set_shared(True)
    server.get_mount_points().add_factory("/flight", factory)
    if a.once:
        # The first client to ask for the video is served; a later one is
        # refused (503). A connection that asks nothing, such as a check
        # that the port listens, does not count.
        served = []

        def describe(client, _ctx):
            if not served:
                served.append(client)
            if client is served[0]:
                return GstRtsp.RTSPStatusCode.OK
            return GstRtsp.RTSPStatusCode.SERVICE_UNAVAILABLE

        server.connect("client-connected",
                       lambda _s, c: c.connect("pre-describe-request", describe))
    if server.attach(None) == 0:
        sys.exit("rtsp_server: cannot listen on 127.0.0.1:%d" % a.port)
    loop = GLib.MainLoop()
    GLib.timeout_add(int(a.timeout_s * 1000), loop.quit)
    for s in (signal.SIGTERM, signal.SIGINT):
        GLib.unix_signal_add(GLib.PRIORITY_DEFAULT, s, loop.quit)
    print("serving rtsp://127.0.0.1:%d/flight" % a.port, flush=True)
    loop.run()


if __name__ == "__main__":
    main()
