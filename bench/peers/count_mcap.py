"""Counts the messages readable in an MCAP file, even a cut one (what a kill -9 left), with the
official `mcap` reader: its streaming reader, read up to the first record that does not parse."""

import json
import sys

from mcap.stream_reader import StreamReader
from mcap.records import Message

count = 0
try:
    with open(sys.argv[1], "rb") as f:
        for record in StreamReader(f, skip_magic=False).records:
            if isinstance(record, Message):
                count += 1
except Exception as e:  # a cut file ends in a record that does not parse
    print(json.dumps({"messages": count, "stopped": str(e)[:200]}))
    sys.exit(0)
print(json.dumps({"messages": count}))
