"""Writes a ROS 1 bag of about SIZE bytes of std_msgs/UInt8MultiArray frames at 30 Hz on
/deixis_bench (uncompressed chunks), for `rosbag info` in `just bench-peers` (Debian's
python3-rosbag, on the system python3).

    python3 write_big_bag.py OUT.bag SIZE [--frame-bytes 230400] [--chunk-bytes 786432]

The defaults are a 320 x 240 RGB frame and rosbag's own chunk threshold (768 KB); small frames
and chunks give a bag with as many chunks as an hour of a lab's recording.
"""

import argparse
import os

import genpy
import rosbag
from std_msgs.msg import UInt8MultiArray

ap = argparse.ArgumentParser()
ap.add_argument("path")
ap.add_argument("size", type=int)
ap.add_argument("--frame-bytes", type=int, default=320 * 240 * 3)
ap.add_argument("--chunk-bytes", type=int, default=768 * 1024)
args = ap.parse_args()
frame = os.urandom(args.frame_bytes)
n = args.size // len(frame) + 1
t0 = 1_700_000_000
with rosbag.Bag(args.path, "w", chunk_threshold=args.chunk_bytes) as bag:
    msg = UInt8MultiArray()
    msg.data = frame
    for i in range(n):
        bag.write("/deixis_bench", msg, genpy.Time(t0) + genpy.Duration(0, i * 33_333_333))
print(n)
