#!/usr/bin/env python3
"""Summarise an .rrd with the Rerun SDK (rerun-sdk, the Python package of the
same version as the server's `rerun` crate), as JSON on stdout:

    {"recordings": [{"application_id": ..., "recording_id": ...}],
     "entities": {"/world/fabrics/1/weft": {
         "static_rows": 0, "rows": 180, "timelines": ["sim_time", "tick"],
         "ticks": [1, 180],
         "columns": {"Points3D:positions": {"rows": 180, "min": 4096, "max": 4096}}}}}

`rows` counts temporal rows; per component column, `rows` is how many rows
carry it and `min`/`max` the instances per row (points, vertices, indices).
The end-to-end tests in tests/e2e/rerun.rs check these against the fabrics
they recorded.
"""
import json
import sys

from rerun.experimental import RrdReader


def lengths(column):
    """Instances per row of one component column (null rows skipped)."""
    out = []
    for value in column.to_pylist():
        if value is None:
            continue
        out.append(len(value) if isinstance(value, list) else 1)
    return out


def main(path):
    reader = RrdReader(path)
    recordings = [{"application_id": r.application_id, "recording_id": r.recording_id} for r in reader.recordings()]
    entities = {}
    for chunk in reader.stream():
        e = entities.setdefault(chunk.entity_path, {"static_rows": 0, "rows": 0, "timelines": set(), "ticks": None, "columns": {}})
        batch = chunk.to_record_batch()
        if chunk.is_static:
            e["static_rows"] += chunk.num_rows
        else:
            e["rows"] += chunk.num_rows
        e["timelines"].update(t for t in chunk.timeline_names if t != "log_time")
        for name in batch.schema.names:
            column = batch.column(name)
            if name == "tick":
                ticks = [t for t in column.to_pylist() if t is not None]
                if ticks:
                    lo, hi = min(ticks), max(ticks)
                    e["ticks"] = [lo, hi] if e["ticks"] is None else [min(lo, e["ticks"][0]), max(hi, e["ticks"][1])]
                continue
            if ":" not in name:
                continue  # row ids, timelines
            n = lengths(column)
            if not n:
                continue
            c = e["columns"].setdefault(name, {"rows": 0, "min": None, "max": None})
            c["rows"] += len(n)
            c["min"] = min(n) if c["min"] is None else min(c["min"], min(n))
            c["max"] = max(n) if c["max"] is None else max(c["max"], max(n))
    for e in entities.values():
        e["timelines"] = sorted(e["timelines"])
    json.dump({"recordings": recordings, "entities": entities}, sys.stdout, indent=1, sort_keys=True)
    print()


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: summarize_rrd.py FILE.rrd")
    main(sys.argv[1])
