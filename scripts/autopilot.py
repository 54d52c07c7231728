#!/usr/bin/env python3
"""A small MAVLink autopilot stand-in for the tests of `deixis live`.

Listens on 127.0.0.1 (MAVLink 2, common dialect, through pymavlink), sends a
heartbeat twice a second as a PX4 quadrotor, acknowledges every COMMAND_INT
and COMMAND_LONG with MAV_RESULT_ACCEPTED, and writes each message it gets
(but heartbeats, which it only counts) to --record as a JSON line. Ends by
itself after --timeout-s, or on SIGTERM / SIGINT.

    python3 scripts/autopilot.py --port 14550 --record got.jsonl --timeout-s 60
"""

import argparse
import json
import os
import signal
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--tcp", action="store_true", help="listen on TCP instead of UDP")
    ap.add_argument("--record", required=True)
    ap.add_argument("--timeout-s", type=float, default=120.0)
    a = ap.parse_args()
    if not (0 < a.port < 65536) or not (0 < a.timeout_s <= 3600):
        sys.exit("autopilot: --port 1-65535 and --timeout-s 0-3600")
    stop = {"now": False}

    def end(*_):
        stop["now"] = True

    signal.signal(signal.SIGTERM, end)
    signal.signal(signal.SIGINT, end)
    where = ("tcpin" if a.tcp else "udpin") + ":127.0.0.1:%d" % a.port
    m = mavutil.mavlink_connection(where, source_system=1, source_component=1, dialect="common")
    deadline = time.monotonic() + a.timeout_s
    beat = 0.0
    heartbeats = 0
    with open(a.record, "w", encoding="utf-8") as rec:
        rec.write(json.dumps({"type": "START", "link": where}) + "\n")
        rec.flush()
        while not stop["now"] and time.monotonic() < deadline:
            now = time.monotonic()
            if now >= beat:
                beat = now + 0.5
                try:
                    m.mav.heartbeat_send(
                        mavutil.mavlink.MAV_TYPE_QUADROTOR,
                        mavutil.mavlink.MAV_AUTOPILOT_PX4,
                        0, 0, mavutil.mavlink.MAV_STATE_ACTIVE)
                except OSError:
                    pass  # nobody has spoken to us yet (UDP has no peer)
            msg = m.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                heartbeats += 1
                if heartbeats == 1:
                    rec.write(json.dumps({"type": "FIRST_HEARTBEAT", "system": msg.get_srcSystem(),
                                          "component": msg.get_srcComponent(),
                                          "mavtype": msg.type}) + "\n")
                    rec.flush()
                continue
            d = msg.to_dict()
            d["system"] = msg.get_srcSystem()
            d["component"] = msg.get_srcComponent()
            d["heartbeats_before"] = heartbeats
            rec.write(json.dumps(d) + "\n")
            rec.flush()
            if kind in ("COMMAND_INT", "COMMAND_LONG"):
                m.mav.command_ack_send(msg.command, mavutil.mavlink.MAV_RESULT_ACCEPTED)
        rec.write(json.dumps({"type": "END", "heartbeats": heartbeats}) + "\n")


if __name__ == "__main__":
    main()
