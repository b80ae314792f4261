"""cordon's MCAP logs read by the `mcap` Python library, an implementation
cordon did not write (the one Foxglove's tools are built on).

`cordon run --log` writes a vehicle run's bus messages to log.mcap; this
reads it with mcap.reader.make_reader (zstd chunks through zstandard),
checks that every channel has the schema name and encodings its topic calls
for, that every message decodes as JSON against the shape its schema
describes, and that the log agrees with the run's own outputs: the last
truth's positions are the summary's final positions, and the scenario
attachment is the scenario file.

The `cordon` binary must be built with the `mcap` feature: CORDON_BIN
names it, else target/debug/cordon.
"""

import json
import math
import os
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]
CORDON = os.environ.get("CORDON_BIN", str(ROOT / "target" / "debug" / "cordon"))

SCENARIO = """
name = "log-pair"
duration = 3.0
law = "blf"

[control]
target_gain = 0.03
formation_gain = 0.01
max_speed = 1.0
rate = 30.0

[target]
motion = "straight"
position = [4.0, 3.0]
velocity = [0.1, 0.0]

[[agents]]
id = "A1"
position = [0.0, 0.0, 0.0]
standoff = 2.0

[[agents]]
id = "A2"
position = [1.5, 0.0, 0.0]
standoff = 2.0

[[edges]]
between = ["A1", "A2"]
desired = 1.5
lower = 1.0
upper = 2.0

[vehicle]
model = "typhoon-h480"
altitude = 1.5
settle = 0.5
physics_rate = 250.0
"""

SCHEMAS = {
    "cordon/world/truth": "cordon.Truth",
    "cordon/agent/A1/state": "cordon.AgentMsg",
    "cordon/agent/A2/state": "cordon.AgentMsg",
    "cordon/foxglove/scene": "foxglove.SceneUpdate",
    "cordon/foxglove/tf": "foxglove.FrameTransforms",
    "cordon/foxglove/pose/A1": "foxglove.PoseInFrame",
    "cordon/foxglove/pose/A2": "foxglove.PoseInFrame",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("mcap")
    sc = d / "pair.toml"
    sc.write_text(SCENARIO)
    out = d / "run"
    p = subprocess.run([CORDON, "run", str(sc), "--out", str(out), "--log", "-q"],
                       capture_output=True, text=True)
    assert p.returncode == 0, (
        f"{CORDON} run --log failed (build it with `--features cordon-cli/mcap` "
        f"or set CORDON_BIN): {p.stderr.strip()}")
    return out


def read(log: Path):
    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(schema, channel, message, json.loads(message.data))
                    for schema, channel, message in reader.iter_messages()]
        attachments = {a.name: a for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return summary, messages, attachments, metadata


def conforms(value, schema) -> bool:
    """Whether `value` has the types and required keys `schema` describes
    (the subset of JSON Schema the log's schemas use)."""
    t = schema.get("type")
    types = t if isinstance(t, list) else [t] if t else []
    kinds = {"object": dict, "array": list, "string": str, "boolean": bool,
             "integer": int, "number": (int, float), "null": type(None)}
    if types and not any(isinstance(value, kinds[k]) and not (k in ("number", "integer") and isinstance(value, bool))
                         for k in types):
        return False
    if "oneOf" in schema:
        return any(value == c.get("const") for c in schema["oneOf"])
    if "enum" in schema and value not in schema["enum"]:
        return False
    if isinstance(value, dict):
        if any(k not in value for k in schema.get("required", [])):
            return False
        props = schema.get("properties", {})
        return all(conforms(v, props[k]) for k, v in value.items() if k in props)
    if isinstance(value, list):
        n = len(value)
        if n < schema.get("minItems", 0) or n > schema.get("maxItems", n):
            return False
        items = schema.get("items")
        return items is None or all(conforms(v, items) for v in value)
    return True


def test_every_channel_has_its_json_schema_and_every_message_conforms(run):
    summary, messages, _, _ = read(run / "log.mcap")
    topics = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert set(SCHEMAS) <= set(topics), sorted(topics)
    for topic, name in SCHEMAS.items():
        s = topics[topic]
        assert s.name == name, topic
        assert s.encoding == "jsonschema", topic
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    steps = json.loads((run / "summary.json").read_text())["steps"]
    counts = summary.statistics.channel_message_counts
    for c in summary.channels.values():
        assert counts[c.id] == steps, c.topic
    parsed = {}
    for schema, channel, _, value in messages:
        body = parsed.setdefault(schema.id, json.loads(schema.data))
        assert conforms(value, body), (channel.topic, value)


def test_the_last_truth_holds_the_runs_final_positions(run):
    _, messages, _, _ = read(run / "log.mcap")
    truths = [v for s, c, m, v in messages if c.topic == "cordon/world/truth"]
    assert truths == sorted(truths, key=lambda v: v["t"])
    last = truths[-1]
    final = {a["id"]: a["final_position"]
             for a in json.loads((run / "summary.json").read_text())["agents"]}
    assert [v["id"] for v in last["vehicles"]] == ["A1", "A2"]
    for v in last["vehicles"]:
        assert v["position"][:2] == pytest.approx(final[v["id"]], abs=1e-12)
        assert v["mode"] == "offboard"
        assert v["position"][2] == pytest.approx(1.5, abs=0.2)


def test_log_times_are_the_messages_simulation_times(run):
    _, messages, _, _ = read(run / "log.mcap")
    for _, c, m, v in messages:
        if "t" in v:
            assert m.log_time == round(v["t"] * 1e9), c.topic
    starts = {v["law_start"] for s, c, m, v in messages if c.topic.endswith("/state")}
    assert len(starts) == 1 and None not in starts


def test_the_scene_and_transforms_follow_the_truth(run):
    _, messages, _, _ = read(run / "log.mcap")
    by_time = {}
    for _, c, m, v in messages:
        by_time.setdefault(m.log_time, {})[c.topic] = v
    t, at = max(by_time.items())
    truth = at["cordon/world/truth"]
    tf = {x["child_frame_id"]: x for x in at["cordon/foxglove/tf"]["transforms"]}
    for v in truth["vehicles"]:
        x = tf[v["id"]]
        assert x["parent_frame_id"] == "world"
        assert [x["translation"][k] for k in "xyz"] == v["position"]
        w, qx, qy, qz = v["attitude"]
        assert [x["rotation"][k] for k in "xyzw"] == [qx, qy, qz, w]
        pose = at[f"cordon/foxglove/pose/{v['id']}"]
        assert pose["frame_id"] == "world"
        assert pose["timestamp"]["sec"] * 10**9 + pose["timestamp"]["nsec"] == t
    scene = {e["id"]: e for e in at["cordon/foxglove/scene"]["entities"]}
    assert set(scene) == {"vehicles", "target", "edges", "standoffs"}
    (edges,) = scene["edges"]["lines"]
    a, b = edges["points"]
    d = math.dist([a[k] for k in "xyz"], [b[k] for k in "xyz"])
    p1, p2 = (v["position"] for v in truth["vehicles"])
    assert d == pytest.approx(math.dist(p1, p2), rel=1e-12)
    (circle,) = scene["standoffs"]["lines"]
    centre = truth["target_position"]
    for p in circle["points"]:
        assert math.dist([p[k] for k in "xyz"], centre) == pytest.approx(2.0, rel=1e-12)


def test_the_log_carries_its_scenario_and_cordon_metadata(run, tmp_path):
    _, _, attachments, metadata = read(run / "log.mcap")
    assert attachments["scenario.toml"].data.decode() == SCENARIO
    assert attachments["scenario.toml"].media_type == "application/toml"
    assert metadata["cordon"]["prefix"] == "cordon"
    version = subprocess.run([CORDON, "--version"], capture_output=True, text=True).stdout.split()[-1]
    assert metadata["cordon"]["version"] == version
