"""Writes a ROS 1 bag of about SIZE bytes of 230,400-byte std_msgs/UInt8MultiArray frames at
30 Hz on /deixis_bench (uncompressed chunks, rosbag's default), for `rosbag info` on a big file
in `just bench-peers` (Debian's python3-rosbag, on the system python3)."""

import os
import sys

import genpy
import rosbag
from std_msgs.msg import UInt8MultiArray

path, size = sys.argv[1], int(sys.argv[2])
frame = os.urandom(320 * 240 * 3)
n = size // len(frame) + 1
t0 = 1_700_000_000
with rosbag.Bag(path, "w") as bag:
    msg = UInt8MultiArray()
    msg.data = frame
    for i in range(n):
        bag.write("/deixis_bench", msg, genpy.Time(t0) + genpy.Duration(0, i * 33_333_333))
print(n)
