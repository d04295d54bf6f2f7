"""A stand-in for the robot's ROS 2 graph, for the DDS tests: a camera and a listener.

``python tests/dds_peer.py publish BAG TOPIC [TOPIC …]`` publishes the messages of a
recorded bag's topics (images, NavSatFix, CameraInfo) on the DDS topics ``rt<TOPIC>``,
in the order and at the rate of their header stamps, once each has a subscriber. The
bag's raw CDR bytes (what rmw wrote) are decoded with rrmon's DDS types and re-encoded
by cyclonedds, so this also checks that those types read ROS 2's encoding.
``python tests/dds_peer.py listen OUT.jsonl`` subscribes to ``/rrmon/rr_bpm``
and ``/rrmon/events`` and writes one JSON line per message until interrupted.

``loopback_env`` writes a Cyclone DDS configuration bound to 127.0.0.1 with multicast
off, so the tests never leave the machine, and picks a random ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import sys
import time
from pathlib import Path

LOOPBACK_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""


def loopback_env(folder: Path) -> dict[str, str]:
    """CYCLONEDDS_URI (loopback only) and a random ROS_DOMAIN_ID, to add to a process env."""
    path = folder / "cyclonedds.xml"
    path.write_text(LOOPBACK_XML)
    return {"CYCLONEDDS_URI": path.as_uri(), "ROS_DOMAIN_ID": str(random.randint(1, 200))}


def _wait_matched(writer: object, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while writer.get_publication_matched_status().current_count < 1:  # type: ignore[attr-defined]
        if time.monotonic() > deadline:
            sys.exit(f"no subscriber matched within {timeout_s:g} s")
        time.sleep(0.05)


def publish(bag: Path, topics: list[str], reliable: bool, speed: float, wait_s: float) -> None:
    from contextlib import closing

    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic
    from rosbags.highlevel import AnyReader

    from rrmon.sources.dds import domain_id, participant, writer_qos
    from rrmon.sources.ros2_types import MESSAGE_TYPES, dds_topic
    from rrmon.sources.rosbag import stamp_s

    with closing(AnyReader([bag])) as reader:
        reader.open()
        conns = [c for c in reader.connections if c.topic in topics]
        messages = [
            (c.topic, MESSAGE_TYPES[c.msgtype].deserialize(bytes(raw)))
            for c, _t, raw in reader.messages(conns)
        ]
    messages.sort(key=lambda m: stamp_s(m[1]))
    dp = participant(domain_id())
    writers = {}
    for topic in topics:
        (cls,) = {type(m) for t, m in messages if t == topic}
        depth = sum(t == topic for t, _m in messages)
        writers[topic] = DataWriter(
            dp, Topic(dp, dds_topic(topic), cls), qos=writer_qos(reliable, depth=depth)
        )
    for writer in writers.values():
        _wait_matched(writer, wait_s)
    time.sleep(0.5)  # let the readers' side of the match settle too
    t0_data, t0_wall = stamp_s(messages[0][1]), time.monotonic()
    for topic, msg in messages:
        delay = (stamp_s(msg) - t0_data) / speed - (time.monotonic() - t0_wall)
        if delay > 0:
            time.sleep(delay)
        writers[topic].write(msg)
    from cyclonedds.util import duration

    for writer in writers.values():
        writer.wait_for_acks(duration(seconds=5))
    print(json.dumps({"published": len(messages)}), flush=True)


def listen(out: Path, namespace: str) -> None:
    from cyclonedds.core import WaitSet
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    from rrmon.sources.dds import domain_id, participant, reader_qos
    from rrmon.sources.ros2_types import Float32_, String_, dds_topic

    dp = participant(domain_id())
    readers = {
        name: DataReader(
            dp, Topic(dp, dds_topic(f"{namespace}/{name}"), cls), reader_qos("reliable")
        )
        for name, cls in (("rr_bpm", Float32_), ("events", String_))
    }
    waitset = WaitSet(dp)
    for r in readers.values():
        waitset.attach(r)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    with out.open("w") as fh:
        print("listening", flush=True)
        while not stop:
            waitset.wait(duration(milliseconds=100))
            for name, r in readers.items():
                for s in r.take(N=64):
                    if getattr(s, "sample_info", None) is None or not s.sample_info.valid_data:
                        continue
                    value = s.data
                    if isinstance(value, float) and math.isnan(value):
                        value = None
                    fh.write(json.dumps({"topic": name, "data": value}) + "\n")
                    fh.flush()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("publish")
    p.add_argument("bag", type=Path)
    p.add_argument("topics", nargs="+")
    p.add_argument("--reliable", action="store_true")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--wait", type=float, default=60.0)
    q = sub.add_parser("listen")
    q.add_argument("out", type=Path)
    q.add_argument("--namespace", default="/rrmon")
    args = parser.parse_args()
    if args.cmd == "publish":
        publish(args.bag, args.topics, args.reliable, args.speed, args.wait)
    else:
        listen(args.out, args.namespace)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
