"""Checks deixis's Foxglove messages against Foxglove's published JSON schemas.

Usage: check_foxglove.py SCHEMA_DIR MESSAGES.jsonl

Each line of MESSAGES.jsonl is {"schema": "foxglove.X", "where": "...", "message": {...}}.
Prints one line per schema with the number of messages checked; on the first message that
does not validate, prints where it is and why, and exits 1.
"""

import json
import sys
from collections import Counter
from pathlib import Path

import jsonschema


def main() -> int:
    schema_dir, messages = Path(sys.argv[1]), Path(sys.argv[2])
    validators = {}
    for path in sorted(schema_dir.glob("*.json")):
        schema = json.loads(path.read_text())
        jsonschema.Draft7Validator.check_schema(schema)
        validators[schema["title"]] = jsonschema.Draft7Validator(schema)
    counts = Counter()
    with messages.open() as lines:
        for line in lines:
            item = json.loads(line)
            validator = validators.get(item["schema"])
            if validator is None:
                print(f"{item['where']}: no Foxglove schema {item['schema']}")
                return 1
            errors = sorted(validator.iter_errors(item["message"]), key=str)
            if errors:
                e = errors[0]
                path = "/".join(str(p) for p in e.absolute_path)
                print(f"{item['where']}: {item['schema']} at /{path}: {e.message}")
                return 1
            counts[item["schema"]] += 1
    for schema, n in sorted(counts.items()):
        print(f"{schema} {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
