"""The hand-written Python recorder of `just bench-peers`: what a researcher writes in an
afternoon with the official `eclipse-zenoh` and `mcap` packages, given the settings deixis's
recorder runs with, so that the two are compared on the design and not on the defaults:

- each key it has seen is declared on the session (as `deixis record` declares them), so zenoh
  routes that key's samples by a cached route;
- its queue is bounded by bytes (64 MiB, the recorder's): zenoh's callback waits while it is
  full, which holds a blocking publisher back instead of growing without bound;
- chunks of 4 MiB (the recorder's), compressed as the bench says (`--compression`; zstd at
  `--zstd-level`, 1 as deixis's event lane; `none` for frames, which deixis's image lane stores
  uncompressed at those rates).

A zenoh subscriber's callback puts each sample on the queue; a writer thread appends them to an
MCAP file (one channel per key). SIGINT drains the queue, finishes the file and prints a JSON
line.

    python py_recorder.py --listen tcp/127.0.0.1:7447 --key 'deixis/bench/**' --out rec.mcap
"""

import argparse
import collections
import json
import signal
import threading
import time

import zenoh
import zstandard
from mcap import writer as mcap_writer
from mcap.writer import CompressionType, Writer

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class ByteQueue:
    """A FIFO bounded by the bytes it holds: put waits while it is over its budget."""

    def __init__(self, budget):
        self.items = collections.deque()
        self.bytes = 0
        self.budget = budget
        self.cond = threading.Condition()

    def put(self, item, size):
        with self.cond:
            while self.items and self.bytes + size > self.budget:
                self.cond.wait()
            self.items.append(item)
            self.bytes += size
            self.cond.notify_all()

    def take_all(self, timeout):
        with self.cond:
            if not self.items:
                self.cond.wait(timeout)
            items, self.items = self.items, collections.deque()
            self.bytes = 0
            self.cond.notify_all()
            return items


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", required=True)
    ap.add_argument("--key", default="deixis/**")
    ap.add_argument("--out", required=True)
    ap.add_argument("--compression", choices=sorted(COMPRESSION), default="zstd")
    ap.add_argument("--zstd-level", type=int, default=1)
    ap.add_argument("--chunk-size", type=int, default=4 << 20)
    ap.add_argument("--queue-bytes", type=int, default=64 << 20)
    args = ap.parse_args()

    # mcap's writer calls zstandard.compress (level 3); deixis's event lane runs level 1.
    level = zstandard.ZstdCompressor(level=args.zstd_level)
    mcap_writer.zstandard.compress = level.compress

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([args.listen]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    samples = ByteQueue(args.queue_bytes)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def on_sample(sample):
        data = sample.payload.to_bytes()
        samples.put((time.time_ns(), str(sample.key_expr), data), len(data))

    subscriber = session.declare_subscriber(args.key, on_sample)
    # The benchmark's publisher waits for a recorder's liveliness token, as deixis's does.
    token = session.liveliness().declare_token("deixis/@recorder/python")

    counts = {"messages": 0, "payload_bytes": 0, "first_ns": None, "last_ns": None}
    declared = []

    def write():
        with open(args.out, "wb") as f:
            writer = Writer(f, chunk_size=args.chunk_size, compression=COMPRESSION[args.compression])
            writer.start(profile="", library="py-recorder")
            channels = {}
            while True:
                batch = samples.take_all(0.1)
                if not batch and stop.is_set():
                    break
                for at, key, data in batch:
                    channel = channels.get(key)
                    if channel is None:
                        channel = writer.register_channel(topic=key, message_encoding="json", schema_id=0)
                        channels[key] = channel
                        declared.append(session.declare_keyexpr(key))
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
