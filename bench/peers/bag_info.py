"""What `rosbag info` reads, timed inside one process past its imports: the bag opened (its
index read) and its topics, types and counts (Debian's python3-rosbag, on the system python3).

    python3 bag_info.py FILE.bag --runs N   # prints {"median_s": ...}
"""

import json
import statistics
import sys
import time

import rosbag

times = []
for _ in range(int(sys.argv[3]) if len(sys.argv) > 3 else 1):
    start = time.perf_counter()
    with rosbag.Bag(sys.argv[1]) as bag:
        bag.get_type_and_topic_info()
        bag.get_message_count()
    times.append(time.perf_counter() - start)
print(json.dumps({"median_s": statistics.median(times), "runs": len(times)}))
