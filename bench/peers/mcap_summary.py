"""Reads an MCAP file's summary with the official `mcap` reader (what a Python user's `info`
does): channels and message counts from the summary section, without reading the data.

    python mcap_summary.py FILE            # once, as a whole process is timed
    python mcap_summary.py FILE --runs N   # N times in this process, past its imports: the median
"""

import json
import statistics
import sys
import time

from mcap.reader import make_reader


def summary(path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary()


if len(sys.argv) > 3 and sys.argv[2] == "--runs":
    times = []
    for _ in range(int(sys.argv[3])):
        start = time.perf_counter()
        summary(sys.argv[1])
        times.append(time.perf_counter() - start)
    print(json.dumps({"median_s": statistics.median(times), "runs": len(times)}))
else:
    s = summary(sys.argv[1])
    print(json.dumps({"channels": len(s.channels), "messages": s.statistics.message_count}))
