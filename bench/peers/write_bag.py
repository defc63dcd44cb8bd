"""Writes a ROS 1 bag of N std_msgs/UInt8MultiArray messages on /deixis_bench at 1 kHz (100
bytes each, the sequence number in the first 8), for the playback comparison of
`just bench-peers` (Debian's python3-rosbag, on the system python3)."""

import struct
import sys

import genpy
import rosbag
from std_msgs.msg import UInt8MultiArray

path, n = sys.argv[1], int(sys.argv[2])
t0 = 1_700_000_000
with rosbag.Bag(path, "w") as bag:
    for i in range(n):
        msg = UInt8MultiArray()
        msg.data = struct.pack("<Q", i) + bytes(92)
        bag.write("/deixis_bench", msg, genpy.Time(t0) + genpy.Duration(0, i * 1_000_000))
