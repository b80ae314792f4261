"""cordon's data bus against eclipse-zenoh, a Zenoh implementation cordon did not write.

A Python Zenoh client of `cordon world --zenoh`'s router reads every key
under `cordon/**` while `cordon agent` flies the world's one vehicle to its
standoff circle: the ground truth, the vehicle's target feed, lidar scans
and camera frames, and the agent's state and gimbal commands, each in the
layout docs/bus.md gives.

The `cordon` binary must be built with the `mavlink` and `zenoh` features:
CORDON_BIN names it, else target/debug/cordon.
"""

import json
import math
import os
import socket
import subprocess
import time
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parents[2]
CORDON = os.environ.get("CORDON_BIN", str(ROOT / "target" / "debug" / "cordon"))

SCENARIO = """
name = "one-agent"
duration = 12.0
law = "blf"

[control]
target_gain = 0.05
formation_gain = 0.004
max_speed = 1.0
rate = 60.0

[target]
motion = "stationary"
position = [6.0, 2.0]

[[agents]]
id = "A1"
position = [0.0, 0.0, 0.0]
standoff = 3.0

[vehicle]
model = "typhoon-h480"
altitude = 3.0
"""


def free_tcp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_pair():
    while True:
        a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        a.bind(("127.0.0.1", 0))
        port = a.getsockname()[1]
        b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            b.bind(("127.0.0.1", port + 1))
            return port
        except OSError:
            continue
        finally:
            a.close()
            b.close()


def test_a_python_zenoh_client_reads_every_key_in_its_documented_layout(tmp_path):
    sc = tmp_path / "one.toml"
    sc.write_text(SCENARIO)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    base = free_udp_pair()
    world = subprocess.Popen(
        [CORDON, "world", str(sc), "-q", "--speed", "4", "--duration", "200", "--zenoh", endpoint,
         "--client-port-base", str(base), "--vehicle-port-base", str(base + 1)],
        stdout=subprocess.DEVNULL,
    )
    agent = None
    try:
        conf = zenoh.Config.from_json5(json.dumps({
            "mode": "client",
            "connect": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}},
        }))
        deadline = time.time() + 20
        session = None
        while session is None:
            try:
                session = zenoh.open(conf)
            except Exception:
                assert time.time() < deadline, "no router"
                time.sleep(0.2)
        sub = session.declare_subscriber("cordon/**")
        agent = subprocess.Popen(
            [CORDON, "agent", str(sc), "--id", "A1", "--mavlink", f"udpin:127.0.0.1:{base}", "--zenoh", endpoint],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        seen = {}
        deadline = time.time() + 90
        while agent.poll() is None:
            assert time.time() < deadline, "the agent did not finish"
            sample = sub.try_recv()
            if sample is None:
                time.sleep(0.002)
                continue
            seen.setdefault(str(sample.key_expr), []).append(json.loads(sample.payload.to_bytes()))
        err = agent.stderr.read()
        assert agent.returncode == 0, err

        truth = seen["cordon/world/truth"]
        assert set(truth[-1]) == {"t", "target_position", "target_velocity", "vehicles", "wind"}
        v = truth[-1]["vehicles"][0]
        assert v["id"] == "A1" and len(v["attitude"]) == 4 and v["mode"] in ("offboard", "hold")
        assert truth[-1]["target_position"] == [6.0, 2.0, 3.0]
        ts = [m["t"] for m in truth]
        assert all(b > a for a, b in zip(ts, ts[1:]))

        target = seen["cordon/vehicle/A1/target"][-1]
        assert target["position"] == [6.0, 2.0, 3.0] and target["velocity"] == [0.0, 0.0, 0.0]
        scans = seen["cordon/vehicle/A1/lidar"]
        assert len(scans) > 10 and all(len(s["ranges"]) == 360 for s in scans)
        # Alone in the sky: nothing returns.
        assert all(r is None for r in scans[-1]["ranges"])
        frames = seen["cordon/vehicle/A1/camera"]
        assert len(frames) > 50 and frames[-1]["detections"] == []

        states = seen["cordon/agent/A1/state"]
        phases = [s["phase"] for s in states]
        assert "climbing" in phases and phases[-1] == "law", sorted(set(phases))
        last = states[-1]
        assert last["failsafe"] is None and last["estimates"] == []
        assert abs(last["target_distance"] - 3.0) < 0.3, last
        # The agent's own position is the world's truth at about that time.
        near = min(truth, key=lambda m: abs(m["t"] - last["t"]))
        dx = [a - b for a, b in zip(last["position"], near["vehicles"][0]["position"])]
        assert math.hypot(*dx) < 0.1, (last, near)
        gimbal = seen["cordon/agent/A1/gimbal"]
        assert all(set(g) == {"t", "yaw"} for g in gimbal[-5:])
        session.close()
    finally:
        for p in (agent, world):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
