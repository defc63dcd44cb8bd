"""Seed corpora for the fuzz targets (`just fuzz`), written under OUT/<target>/, from what the
repository holds: the MCAP conformance suite, the golden recordings (their events, and a
cut-down session of their first events), the configs and scenes, the hostile LLM answers, and a
small ROS 1 bag and ROS 2 MCAP file written like the import tests' (tests/py/ros_export.py).

Usage: fuzz_seeds.py OUT
"""

import base64
import glob
import hashlib
import os
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAX_SEED = 64 * 1024


def put(out, target, data):
    folder = os.path.join(out, target)
    os.makedirs(folder, exist_ok=True)
    name = hashlib.sha1(data).hexdigest()
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data)


def golden_sessions():
    return sorted(glob.glob(os.path.join(ROOT, "recordings", "golden*", "input", "*.mcap")))


def mcap_seeds(out):
    for path in glob.glob(os.path.join(ROOT, "recordings/tests/data/mcap-conformance/**/*.mcap"), recursive=True):
        with open(path, "rb") as f:
            data = f.read()
        put(out, "mcap_file", data)
        put(out, "ros_import", data)
    # A deixis session cut down to its first events, chunked and indexed like the recorder's.
    for path in golden_sessions():
        with open(path, "rb") as f:
            reader = make_reader(f)
            import io

            buf = io.BytesIO()
            w = Writer(buf, chunk_size=4096, compression=CompressionType.LZ4)
            w.start(profile="deixis", library="fuzz_seeds.py")
            ids, n = {}, 0
            for schema, channel, message in reader.iter_messages():
                if len(message.data) > 2048:
                    continue
                if channel.topic not in ids:
                    sid = w.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
                    ids[channel.topic] = w.register_channel(channel.topic, channel.message_encoding, sid, channel.metadata)
                w.add_message(ids[channel.topic], message.log_time, message.data, message.publish_time, message.sequence)
                n += 1
                if n == 60:
                    break
            w.finish()
            put(out, "mcap_file", buf.getvalue())


def event_seeds(out):
    seen = {}
    for path in golden_sessions():
        with open(path, "rb") as f:
            for _, channel, message in make_reader(f).iter_messages():
                parts = channel.topic.split("/", 3)
                if len(parts) < 4 or len(message.data) > MAX_SEED:
                    continue
                stream = parts[3]
                if seen.get(stream, 0) >= 3:
                    continue
                seen[stream] = seen.get(stream, 0) + 1
                put(out, "event", stream.encode() + b"\n" + message.data)


def agents_seeds(out):
    # Runs of a recorded trial's events (camera frames left out), as the agents target reads
    # them: records split by 0xFF, each STREAM\nPAYLOAD.
    for path in golden_sessions():
        with open(path, "rb") as f:
            run = []
            for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
                parts = channel.topic.split("/", 3)
                if len(parts) < 4 or len(message.data) > 4096 or b"\xff" in message.data:
                    continue
                run.append(parts[3].encode() + b"\n" + message.data)
                if len(run) == 40:
                    put(out, "agents", b"\xff".join(run))
                    run = []
                    if len(os.listdir(os.path.join(out, "agents"))) >= 12:
                        return


def config_seeds(out):
    patterns = ["config/*.toml", "agents/participant/scenes/*.toml", "recordings/golden*/study.toml"]
    for pattern in patterns:
        for path in glob.glob(os.path.join(ROOT, pattern)):
            with open(path, "rb") as f:
                put(out, "config", f.read())


def program_seeds(out):
    for i, path in enumerate(sorted(glob.glob(os.path.join(ROOT, "agents/planner/tests/hostile/*.txt")))):
        with open(path, "rb") as f:
            put(out, "program", bytes([i % 36]) + f.read())
    good = [
        "```python\npos = detect_referred_obj_pos('pointing')\npick_up_obj_at_pos(pos)\n"
        "move_gripper_to_pos(detect_hand_center_pos())\nopen_gripper()\n```\n",
        "names = get_obj_names()\nfor n in names:\n    say(n)\n",
        "p = detect_referred_obj_pos('pointing')\nopen_drawer_at_pos(p)\n",
        "move_in_direction('left', 0.1)\nsay('done', kind='statement')\n",
    ]
    for i, text in enumerate(good):
        put(out, "program", bytes([i * 7]) + text.encode())


def ros_seeds(out):
    sys.path.insert(0, os.path.join(ROOT, "tests", "py"))
    import ros_export

    rgb = bytes(range(48))  # 4 x 4 pixels
    image = {"timestamp": {"sec": 1, "nsec": 5}, "frame_id": "camera_0", "width": 4, "height": 4,
             "data": base64.b64encode(rgb).decode()}
    info = {"frame_id": "camera_0", "intrinsics": {"fx": 4.0, "fy": 4.0, "cx": 2.0, "cy": 2.0, "width": 4, "height": 4}}
    audio = {"stamp_ns": 1_000_000_123, "data": base64.b64encode(bytes(64)).decode()}
    tiny = [("image", "0", 1_000_000_000, image), ("info", "0", 1_000_000_000, info),
            ("audio", "mic0", 1_100_000_000, audio)]
    ros_export.frames = lambda _session: iter(tiny)
    for kind, write in [("bag", ros_export.write_bag), ("ros2", ros_export.write_ros2)]:
        path = os.path.join(out, f"tiny.{kind}")
        try:
            write(None, path)
        except ImportError as e:  # no python3-rosbag: the conformance files still seed it
            print(f"fuzz_seeds: no ROS 1 seed ({e})", file=sys.stderr)
            continue
        with open(path, "rb") as f:
            put(out, "ros_import", f.read())
        os.remove(path)


def main():
    out = sys.argv[1]
    mcap_seeds(out)
    event_seeds(out)
    agents_seeds(out)
    config_seeds(out)
    program_seeds(out)
    ros_seeds(out)
    for target in sorted(os.listdir(out)):
        if os.path.isdir(os.path.join(out, target)):
            print(f"fuzz_seeds: {target}: {len(os.listdir(os.path.join(out, target)))} seeds")


main()
