"""Counts the messages in a ROS 1 bag (Debian's python3-rosbag, on the system python3); an
unindexed `.bag.active` that a kill -9 left is reindexed first, as `rosbag reindex` would."""

import json
import sys

import rosbag

path = sys.argv[1]
try:
    with rosbag.Bag(path) as bag:
        print(json.dumps({"messages": bag.get_message_count()}))
except rosbag.ROSBagUnindexedException:
    with rosbag.Bag(path, "a", allow_unindexed=True) as bag:
        for _ in bag.reindex():
            pass
    with rosbag.Bag(path) as bag:
        print(json.dumps({"messages": bag.get_message_count(), "reindexed": True}))
except Exception as e:
    print(json.dumps({"messages": 0, "error": str(e)[:200]}))
