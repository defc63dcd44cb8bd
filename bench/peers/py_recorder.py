"""The hand-written Python recorder of `just bench-peers`: what a researcher writes in an
afternoon with the official `eclipse-zenoh` and `mcap` packages. A zenoh subscriber's callback
puts each sample on a queue; a writer thread appends them to an MCAP file (chunked, zstd, one
channel per key). SIGINT drains the queue, finishes the file and prints a JSON line.

    python py_recorder.py --listen tcp/127.0.0.1:7447 --key 'deixis/bench/**' --out rec.mcap
"""

import argparse
import json
import queue
import signal
import threading
import time

import zenoh
from mcap.writer import CompressionType, Writer


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", required=True)
    ap.add_argument("--key", default="deixis/**")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([args.listen]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    samples = queue.Queue()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def on_sample(sample):
        samples.put((time.time_ns(), str(sample.key_expr), sample.payload.to_bytes()))

    subscriber = session.declare_subscriber(args.key, on_sample)
    # The benchmark's publisher waits for a recorder's liveliness token, as deixis's does.
    token = session.liveliness().declare_token("deixis/@recorder/python")

    counts = {"messages": 0, "payload_bytes": 0, "first_ns": None, "last_ns": None}

    def write():
        with open(args.out, "wb") as f:
            writer = Writer(f, compression=CompressionType.ZSTD)
            writer.start(profile="", library="py-recorder")
            channels = {}
            while not (stop.is_set() and samples.empty()):
                try:
                    at, key, data = samples.get(timeout=0.1)
                except queue.Empty:
                    continue
                channel = channels.get(key)
                if channel is None:
                    channel = writer.register_channel(topic=key, message_encoding="json", schema_id=0)
                    channels[key] = channel
                writer.add_message(channel_id=channel, log_time=at, data=data, publish_time=at)
                counts["messages"] += 1
                counts["payload_bytes"] += len(data)
                counts["first_ns"] = counts["first_ns"] or at
                counts["last_ns"] = at
            writer.finish()

    thread = threading.Thread(target=write)
    thread.start()
    while not stop.is_set():
        time.sleep(0.05)
    thread.join()
    token.undeclare()
    subscriber.undeclare()
    session.close()
    span = (counts["last_ns"] or 0) - (counts["first_ns"] or 0)
    print(json.dumps({"messages": counts["messages"], "payload_bytes": counts["payload_bytes"], "span_ns": span}), flush=True)


if __name__ == "__main__":
    main()
