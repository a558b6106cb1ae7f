#!/usr/bin/env python3
"""Reads the Foxglove recordings a run wrote (`--foxglove`) with independent
tools (the `mcap` and `mcap-protobuf-support` packages) and checks them:
every channel has the expected Foxglove schema and protobuf encoding, every
message decodes, every topic has one message per frame, the tracks agree
with states.csv (ids and positions per frame), the warnings with
warnings.csv (one Log per warned track and method of the filtered variant),
clouds are packed float32 x/y/z and the ground plane is level; the frame
tree has a single root (base_link, the bag's own tf root); the JSON channel
of per-track values (what Foxglove's Plot panel draws) has a JSON schema,
one entry per track, and the risk values of warnings.csv.

    python3 scripts/check_foxglove_mcap.py RUN_DIR...   (each holding foxglove.mcap and the CSV files)
"""
import csv
import json
import os
import struct
import sys
from collections import Counter, defaultdict

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

EXPECTED = {
    "/pedrisk/cloud": "foxglove.PointCloud",
    "/pedrisk/obstacles": "foxglove.PointCloud",
    "/pedrisk/holes": "foxglove.PointCloud",
    "/pedrisk/ground": "foxglove.SceneUpdate",
    "/pedrisk/clusters": "foxglove.SceneUpdate",
    "/pedrisk/tracks": "foxglove.SceneUpdate",
    "/pedrisk/warnings": "foxglove.Log",
    "/tf": "foxglove.FrameTransforms",
    "/pedrisk/assessments": "pedrisk.TrackAssessments",
}
JSON_TOPICS = {"/pedrisk/assessments"}


def fail(msg):
    print(f"check_foxglove_mcap: FAIL: {msg}")
    sys.exit(1)


def t_key(t):
    return round(float(t), 6)


def check(run):
    path = os.path.join(run, "foxglove.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {}
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            want = ("json", "jsonschema") if ch.topic in JSON_TOPICS else ("protobuf", "protobuf")
            if (ch.message_encoding, schema.encoding) != want:
                fail(f"{path}: {ch.topic}: encoding {ch.message_encoding}/{schema.encoding}, not {want}")
            if ch.topic in JSON_TOPICS:
                json.loads(schema.data)  # the schema itself is JSON
            topics[ch.topic] = schema.name
        if topics != EXPECTED:
            fail(f"{path}: channels {topics}, expected {EXPECTED}")
        counts = Counter()
        tracks = {}
        logs = Counter()
        frames = set()
        assessments = {}
        parents, children = set(), set()
        for schema, channel, message in reader.iter_messages(topics=sorted(JSON_TOPICS)):
            doc = json.loads(message.data)
            t = t_key(message.log_time * 1e-9)
            counts[channel.topic] += 1
            if t_key(doc["timestamp"]["sec"] + doc["timestamp"]["nsec"] * 1e-9) != t:
                fail(f"{path}: {channel.topic}: stamp {doc['timestamp']} != log time {t}")
            for row in doc["tracks"]:
                if not (0.0 <= row["risk"] <= 1.0) or row["distance_m"] < 0:
                    fail(f"{path}: assessments at {t}: {row}")
            assessments[t] = {row["id"]: row for row in doc["tracks"]}
        protobuf_topics = sorted(set(EXPECTED) - JSON_TOPICS)
        for schema, channel, message, msg in reader.iter_decoded_messages(topics=protobuf_topics):
            counts[channel.topic] += 1
            t = t_key(message.log_time * 1e-9)
            stamp = None
            if channel.topic == "/pedrisk/tracks":
                frames.add(t)
                rows = {}
                for e in msg.entities:
                    md = {kv.key: kv.value for kv in e.metadata}
                    rows[int(md["id"])] = (float(md["px_m"]), float(md["py_m"]))
                    if e.frame_id != "base_link" or len(e.cubes) != 1 or len(e.texts) != 1:
                        fail(f"{path}: track entity {e.id} at {t}: frame {e.frame_id}, {len(e.cubes)} cubes")
                tracks[t] = rows
                if msg.deletions and msg.deletions[0].type != 1:
                    fail(f"{path}: track update at {t} does not clear the topic first")
                stamp = msg.entities[0].timestamp if msg.entities else None
            elif channel.topic == "/pedrisk/warnings":
                if msg.level != 3:
                    fail(f"{path}: warning at {t} has level {msg.level}, not WARNING")
                track = int(msg.message.split("track ")[1].split()[0])
                logs[(t, track, msg.name)] += 1
                stamp = msg.timestamp
            elif schema.name == "foxglove.PointCloud":
                names = [(fl.name, fl.offset, fl.type) for fl in msg.fields]
                if names != [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)] or msg.point_stride != 12:
                    fail(f"{path}: {channel.topic}: fields {names}, stride {msg.point_stride}")
                if len(msg.data) % 12:
                    fail(f"{path}: {channel.topic}: {len(msg.data)} bytes is not whole points")
                for (x, y, z) in struct.iter_unpack("<3f", msg.data[: 12 * 50]):
                    if not all(abs(c) < 100 for c in (x, y, z)):
                        fail(f"{path}: {channel.topic}: point ({x}, {y}, {z}) is absurd")
                stamp = msg.timestamp
            elif channel.topic == "/pedrisk/ground":
                for e in msg.entities:
                    q = e.cubes[0].pose.orientation
                    # Level within 10°: the rotation's axis part is small.
                    if (q.x * q.x + q.y * q.y) ** 0.5 > 0.09:
                        fail(f"{path}: ground plane at {t} tilted: {q}")
            elif channel.topic == "/tf":
                if len(msg.transforms) != 3:
                    fail(f"{path}: /tf at {t} has {len(msg.transforms)} transforms, expected 3 cameras")
                parents.update(tf.parent_frame_id for tf in msg.transforms)
                children.update(tf.child_frame_id for tf in msg.transforms)
            if stamp is not None and t_key(stamp.seconds + stamp.nanos * 1e-9) != t:
                fail(f"{path}: {channel.topic}: stamp {stamp} != log time {t}")
    roots = parents - children
    if roots != {"base_link"} or len(children & parents):
        fail(f"{path}: /tf roots {sorted(roots)}, expected the single root base_link")
    n = counts["/pedrisk/tracks"]
    for topic in EXPECTED:
        if topic != "/pedrisk/warnings" and counts[topic] != n:
            fail(f"{path}: {topic} has {counts[topic]} messages, /pedrisk/tracks {n}")

    states = defaultdict(dict)
    with open(os.path.join(run, "states.csv")) as f:
        for r in csv.DictReader(f):
            states[t_key(r["t_s"])][int(r["id"])] = (float(r["px_m"]), float(r["py_m"]))
    for t, rows in states.items():
        got = tracks.get(t)
        if got is None or set(got) != set(rows):
            fail(f"{path}: tracks at {t}: {sorted(got or {})}, states.csv {sorted(rows)}")
        for i, (x, y) in rows.items():
            if abs(got[i][0] - x) > 1e-3 or abs(got[i][1] - y) > 1e-3:
                fail(f"{path}: track {i} at {t}: {got[i]} vs states.csv ({x}, {y})")
    frames_with_tracks = sum(1 for rows in tracks.values() if rows)
    if frames_with_tracks != len(states):
        fail(f"{path}: {frames_with_tracks} frames with tracks, states.csv has {len(states)}")

    # The plotted values are the run's: ids per frame, and warnings.csv's risk.
    for t, rows in tracks.items():
        if set(assessments.get(t, {})) != set(rows):
            fail(f"{path}: assessments at {t}: ids {sorted(assessments.get(t, {}))}, tracks {sorted(rows)}")
    risk_rows = 0
    with open(os.path.join(run, "warnings.csv")) as f:
        for r in csv.DictReader(f):
            if r["method"] == "risk" and r["variant"] == "plain":
                got = assessments[t_key(r["t_s"])][int(r["id"])]["risk"]
                if abs(got - float(r["value"])) > 1e-9:
                    fail(f"{path}: risk of track {r['id']} at {r['t_s']}: {got} plotted, {r['value']} in warnings.csv")
                risk_rows += 1

    variant = "jpdaf" if os.path.basename(os.path.normpath(run)) == "jpdaf" else "hysteresis"
    want = Counter()
    with open(os.path.join(run, "warnings.csv")) as f:
        for r in csv.DictReader(f):
            if r["variant"] == variant and r["warn"] == "1":
                want[(t_key(r["t_s"]), int(r["id"]), r["method"])] += 1
    if logs != want:
        diff = (logs - want) + (want - logs)
        fail(f"{path}: warnings differ from warnings.csv ({variant}): {list(diff.items())[:5]}")
    print(
        f"check_foxglove_mcap: {path}: OK: {len(topics)} channels, {n} frames, "
        f"{sum(len(r) for r in tracks.values())} track states, {sum(logs.values())} warnings and {risk_rows} "
        "plotted risks match the CSV files; one tf root (base_link)"
    )


def main():
    if len(sys.argv) < 2:
        fail("usage: check_foxglove_mcap.py RUN_DIR...")
    for run in sys.argv[1:]:
        check(run)


if __name__ == "__main__":
    main()
