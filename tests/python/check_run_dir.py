"""Independent readers of a seebelow trial directory (run by tests/tests/it/records.rs).

    check_run_dir.py schemas RUN_DIR SCHEMA_DIR
        validates every JSON file, every JSON line and every CSV row of RUN_DIR against the
        published schemas in SCHEMA_DIR (the `jsonschema` package);
    check_run_dir.py mcap RUN_DIR
        reads RUN_DIR/recording.mcap with the `mcap` package (CRCs checked) and compares its
        message counts, timestamps and values with the CSV files.

Prints one line per check and exits non-zero on the first mismatch.
"""

import csv
import json
import math
import pathlib
import sys


def fail(message):
    print(f"FAIL: {message}")
    sys.exit(1)


def csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def typed(row, schema):
    """A CSV row (strings) as the JSON object its schema describes."""
    out = {}
    for key, value in row.items():
        kinds = schema["properties"].get(key, {}).get("type", "string")
        kinds = kinds if isinstance(kinds, list) else [kinds]
        if "integer" in kinds:
            out[key] = int(value)
        elif "number" in kinds:
            out[key] = float(value)
        else:
            out[key] = value
    return out


# The record schema version this checker knows (seebelow_runtime::records::SCHEMA_VERSION).
SCHEMA_VERSION = 2

# Files every finished trial has, each with at least one record.
REQUIRED = {
    "summary.json",
    "provenance.json",
    "timing.json",
    "events.jsonl",
    "safety.jsonl",
    "palpations.csv",
    "waypoints.csv",
    "grid.csv",
    "estimate.csv",
    "location.json",
}


def check_schemas(run_dir, schema_dir):
    import jsonschema

    checked = 0
    for schema_path in sorted(schema_dir.glob("*.schema.json")):
        name = schema_path.name[: -len(".schema.json")]
        if name == "sweep-summary":
            continue
        file = run_dir / (name if "." in name else name + ".json")
        if not file.exists():
            continue
        schema = json.loads(schema_path.read_text())
        validator = jsonschema.Draft202012Validator(schema)
        if file.suffix == ".json":
            documents = [json.loads(file.read_text())]
        elif file.suffix == ".jsonl":
            documents = [json.loads(l) for l in file.read_text().splitlines() if l.strip()]
        else:
            documents = [typed(r, schema) for r in csv_rows(file)]
        for i, doc in enumerate(documents):
            errors = sorted(validator.iter_errors(doc), key=lambda e: e.path)
            if errors:
                fail(f"{file.name} #{i + 1}: {errors[0].message}")
            if file.suffix != ".csv" and doc.get("schema_version") != SCHEMA_VERSION:
                fail(f"{file.name} #{i + 1}: schema_version is {doc.get('schema_version')}")
        if not documents and file.name in REQUIRED:
            fail(f"{file.name} holds no records")
        print(f"ok {file.name}: {len(documents)} records valid against {schema_path.name}")
        checked += 1
    missing = {f for f in REQUIRED if not (run_dir / f).exists()}
    if missing:
        fail(f"missing: {sorted(missing)}")


def check_mcap(run_dir):
    from mcap.reader import make_reader

    messages = {}
    schemas = {}
    with open(run_dir / "recording.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            fail("recording.mcap has no summary section")
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            messages.setdefault(channel.topic, []).append((message, json.loads(message.data)))
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
    for topic, (name, encoding, message_encoding) in schemas.items():
        if encoding != "jsonschema" or message_encoding != "json" or not name.startswith("foxglove."):
            fail(f"{topic}: schema {name} ({encoding}, {message_encoding})")

    palpations = csv_rows(run_dir / "palpations.csv")
    ticks = sum(int(r["ticks"]) for r in palpations)
    for topic in ["/tip_pose", "/force"]:
        got = len(messages.get(topic, []))
        if got != ticks:
            fail(f"{topic}: {got} messages, palpations.csv counts {ticks} ticks")
        print(f"ok {topic}: {got} messages = sum of palpations.csv ticks")
    times = [m.log_time for m, _ in messages["/tip_pose"]]
    if times != sorted(times):
        fail("/tip_pose log times are not increasing")
    if len(set(times)) != len(times):
        fail("/tip_pose has two messages at one time")

    waypoints = csv_rows(run_dir / "waypoints.csv")
    got = messages.get("/waypoints", [])
    if len(got) != len(waypoints):
        fail(f"/waypoints: {len(got)} messages, waypoints.csv has {len(waypoints)} rows")
    for (m, data), row in zip(got, waypoints):
        if m.log_time != round(float(row["t_s"]) * 1e9):
            fail(f"/waypoints: log time {m.log_time} ns, waypoints.csv t_s {row['t_s']}")
        stamp = data["timestamp"]["sec"] * 10**9 + data["timestamp"]["nsec"]
        if stamp != m.log_time:
            fail(f"/waypoints: timestamp {stamp} differs from log time {m.log_time}")
        p = data["pose"]["position"]
        for axis in "xyz":
            if not math.isclose(p[axis], float(row[f"{axis}_m"]), rel_tol=0, abs_tol=1e-12):
                fail(f"/waypoints: {axis} {p[axis]} differs from {row[axis + '_m']}")
    print(f"ok /waypoints: {len(got)} messages = waypoints.csv rows, same times and positions")

    estimate = csv_rows(run_dir / "estimate.csv")
    grid = csv_rows(run_dir / "grid.csv")
    valid = [r for r in grid if r["valid"] == "1"]
    (_, last), = messages["/estimate"][-1:]
    stride = last["point_stride"]
    import base64
    import struct

    data = base64.b64decode(last["data"])
    if len(data) != stride * len(valid):
        fail(f"/estimate: {len(data) // stride} points, grid.csv has {len(valid)} valid cells")
    by_cell = {r["cell"]: r for r in estimate}
    names = [f["name"] for f in last["fields"]]
    for i, cell in enumerate(valid):
        values = struct.unpack_from(f"<{len(names)}d", data, i * stride)
        point = dict(zip(names, values))
        row = by_cell[cell["cell"]]
        if not math.isclose(point["p_tumor"], float(row["p_tumor"]), abs_tol=1e-12):
            fail(f"/estimate: cell {cell['cell']} p_tumor {point['p_tumor']} vs {row['p_tumor']}")
        if not math.isclose(point["x"], float(cell["x_m"]), abs_tol=1e-12):
            fail(f"/estimate: cell {cell['cell']} x {point['x']} vs grid.csv {cell['x_m']}")
    print(f"ok /estimate: {len(valid)} points = valid grid.csv cells, p_tumor = estimate.csv")

    with open(run_dir / "scan.ply", "rb") as f:
        header = f.read(400).split(b"end_header")[0].decode("ascii", "replace")
    vertices = int(next(l.split()[2] for l in header.splitlines() if l.startswith("element vertex")))
    (_, scan), = messages["/scan"]
    if len(base64.b64decode(scan["data"])) != vertices * scan["point_stride"]:
        fail(f"/scan: point count differs from scan.ply's {vertices} vertices")
    print(f"ok /scan: {vertices} points = scan.ply vertices")

    surfaces = {d["entities"][0]["id"] for _, d in messages["/surfaces"]}
    for needed in ["surface_mesh", "roi_mesh", "reconstruction"]:
        if needed not in surfaces:
            fail(f"/surfaces: no {needed} (got {sorted(surfaces)})")
    stats = summary.statistics
    total = sum(len(v) for v in messages.values())
    if stats.message_count != total:
        fail(f"statistics count {stats.message_count} messages, read {total}")
    print(f"ok recording.mcap: {total} messages on {len(messages)} topics, statistics agree")


def main():
    if len(sys.argv) < 3:
        fail(__doc__)
    run_dir = pathlib.Path(sys.argv[2])
    if sys.argv[1] == "schemas":
        check_schemas(run_dir, pathlib.Path(sys.argv[3]))
    elif sys.argv[1] == "mcap":
        check_mcap(run_dir)
    else:
        fail(__doc__)


if __name__ == "__main__":
    main()
