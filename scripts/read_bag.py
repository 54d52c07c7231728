#!/usr/bin/env python3
"""Reads a ROS 2 bag in MCAP (as `deixis live --mcap` writes it) with the
MCAP project's own Python reader and its ROS 2 decoder (mcap,
mcap-ros2-support; pinned in scripts/requirements-test.txt), and prints one
JSON line per message: topic, schema, log time and the decoded fields.

    python3 scripts/read_bag.py session.mcap
"""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def fields(msg, schema):
    if schema == "std_msgs/msg/String":
        return {"data": msg.data}
    if schema == "geometry_msgs/msg/PointStamped":
        return {"frame_id": msg.header.frame_id, "sec": msg.header.stamp.sec,
                "nanosec": msg.header.stamp.nanosec,
                "point": [msg.point.x, msg.point.y, msg.point.z]}
    if schema == "sensor_msgs/msg/CompressedImage":
        return {"frame_id": msg.header.frame_id, "format": msg.format, "bytes": len(msg.data),
                "jpeg": bytes(msg.data[:2]) == b"\xff\xd8"}
    return {}


def main():
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        print(json.dumps({"profile": header.profile, "library": header.library}))
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            print(json.dumps({"topic": channel.topic, "schema": schema.name, "encoding": channel.message_encoding,
                              "log_time": message.log_time, **fields(decoded, schema.name)}))


if __name__ == "__main__":
    main()
