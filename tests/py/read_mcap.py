"""Reads an MCAP file with the official Python `mcap` reader, CRCs checked, and prints counts.

Usage: read_mcap.py FILE. Prints one JSON object: messages per topic, schema names, and the
number of attachments and metadata records. Exits non-zero on any reader error.
"""
import json
import sys

from mcap.reader import make_reader
from mcap.decoder import DecoderFactory  # noqa: F401  (import proves the full package loads)


def main(path: str) -> None:
    counts: dict[str, int] = {}
    schemas: set[str] = set()
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        library = reader.get_header().library
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema is not None:
                schemas.add(schema.name)
        attachments = list(reader.iter_attachments())
        metadata = list(reader.iter_metadata())
    # A second pass through the streaming (non-seeking) reader, also with CRCs.
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        streamed = sum(1 for r in StreamReader(f, validate_crcs=True).records if type(r).__name__ == "Message")
    print(json.dumps({
        "messages": sum(counts.values()),
        "streamed_messages": streamed,
        "topics": counts,
        "schemas": sorted(schemas),
        "attachments": [a.name for a in attachments],
        "metadata": [m.name for m in metadata],
        "has_summary": summary is not None,
        "library": library,
    }, sort_keys=True))


if __name__ == "__main__":
    main(sys.argv[1])
