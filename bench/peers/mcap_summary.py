"""Reads an MCAP file's summary with the official `mcap` reader (what a Python user's `info`
does): channels and message counts from the summary section, without reading the data."""

import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    summary = make_reader(f).get_summary()
print(json.dumps({"channels": len(summary.channels), "messages": summary.statistics.message_count}))
