"""Reads a `deixis view --save` file back through rerun's own SDK and prints, as JSON, every
entity with its archetypes, each camera's first Transform3D and Pinhole values, and each video
stream's codec, sample and keyframe counts and the SHA-256 of its samples in order, and each
encoded depth image stream's blob count, media types and the SHA-256 of its blobs in order.

Usage: check_rrd.py FILE.rrd
"""
import hashlib
import json
import sys

import rerun.experimental as rre


def main(path):
    entities = {}
    cameras = {}
    video = {}
    depth = {}
    for chunk in rre.RrdReader(path).stream():
        entity = chunk.entity_path
        batch = chunk.to_record_batch()
        for field, column in zip(batch.schema, batch.columns):
            meta = field.metadata or {}
            archetype = meta.get(b"rerun:archetype", b"").decode()
            component = meta.get(b"rerun:component", b"").decode()
            if not archetype:
                continue
            entities.setdefault(entity, set()).add(archetype.rsplit(".", 1)[-1])
            if archetype.endswith("VideoStream"):
                v = video.setdefault(entity, {"samples": 0, "keyframes": 0, "hash": hashlib.sha256()})
                for value in column.to_pylist():
                    if value is None:
                        continue
                    for item in value:
                        if component.endswith(":sample"):
                            v["samples"] += 1
                            v["hash"].update(bytes(item))
                        elif component.endswith(":is_keyframe") and item:
                            v["keyframes"] += 1
                        elif component.endswith(":codec"):
                            v["codec"] = item
            if archetype.endswith("EncodedDepthImage"):
                d = depth.setdefault(entity, {"blobs": 0, "media_types": set(), "hash": hashlib.sha256()})
                for value in column.to_pylist():
                    if value is None:
                        continue
                    for item in value:
                        if component.endswith(":blob"):
                            d["blobs"] += 1
                            d["hash"].update(bytes(item))
                        elif component.endswith(":media_type"):
                            d["media_types"].add(item)
            if entity.startswith("/world/cameras/") and entity.count("/") == 3:
                values = column.to_pylist()
                first = next((v for v in values if v is not None), None)
                # One row holds a batch of one: the value itself.
                if isinstance(first, list) and len(first) == 1:
                    first = first[0]
                if first is not None:
                    cameras.setdefault(entity, {}).setdefault(component, first)
    print(json.dumps(
        {
            "entities": {e: sorted(a) for e, a in sorted(entities.items())},
            "cameras": cameras,
            "video": {
                e: {"codec": v.get("codec"), "samples": v["samples"], "keyframes": v["keyframes"],
                    "sha256": v["hash"].hexdigest()}
                for e, v in sorted(video.items())
            },
            "depth": {
                e: {"blobs": d["blobs"], "media_types": sorted(d["media_types"]),
                    "sha256": d["hash"].hexdigest()}
                for e, d in sorted(depth.items())
            },
        },
        indent=1,
        default=str,
    ))


if __name__ == "__main__":
    main(sys.argv[1])
