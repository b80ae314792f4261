"""cordon's MAVLink ends against pymavlink, an implementation cordon did not write.

1. pymavlink is an offboard client of `cordon world`: it hears the vehicle's
   HEARTBEAT, streams velocity setpoints, arms, switches to OFFBOARD, checks
   the COMMAND_ACKs and the HEARTBEAT's PX4 custom mode, and sees
   LOCAL_POSITION_NED move the way it commanded.
2. pymavlink plays the autopilot for `cordon agent`: it sends HEARTBEAT and
   LOCAL_POSITION_NED of a vehicle it moves by the setpoints it receives
   (a kinematic stand-in for PX4, its clock four times faster than the wall),
   ACKs the commands, and decodes the agent's setpoints: MAV_FRAME_LOCAL_NED
   velocities, streamed before the first command, climbing first, then
   pointing at the target while the vehicle is outside its standoff circle.

The `cordon` binary must be built with the `mavlink` feature: CORDON_BIN
names it, else target/debug/cordon.
"""

import math
import os
import socket
import subprocess
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

ROOT = Path(__file__).resolve().parents[2]
CORDON = os.environ.get("CORDON_BIN", str(ROOT / "target" / "debug" / "cordon"))

SCENARIO = """
name = "one-agent"
duration = 25.0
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

VELOCITY_ONLY = 0x0DC7
OFFBOARD = 6 << 16
HOLD = 4 << 16 | 3 << 24


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module", autouse=True)
def cordon_has_mavlink():
    """The binary must have `cordon world`: a build without the feature fails here, not later."""
    out = subprocess.run([CORDON, "world", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, (
        f"{CORDON} has no `world` command: build it with `--features cordon-cli/mavlink` "
        f"or set CORDON_BIN ({out.stderr.strip()})")


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    p = tmp_path / "one-agent.toml"
    p.write_text(SCENARIO)
    return p


@pytest.fixture
def procs():
    started: list[subprocess.Popen] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


def test_pymavlink_flies_a_world_vehicle_in_offboard(scenario, procs):
    client, vehicle = free_port(), free_port()
    procs.append(subprocess.Popen(
        [CORDON, "world", str(scenario), "-q", "--speed", "2", "--duration", "120",
         "--client-port-base", str(client), "--vehicle-port-base", str(vehicle)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
    ))
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{client}", dialect="common",
                                   source_system=255, source_component=190)
    hb = m.wait_heartbeat(timeout=15)
    assert hb is not None, "no heartbeat from cordon world"
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.type == mavlink.MAV_TYPE_HEXAROTOR
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    sys_id, comp_id = hb.get_srcSystem(), hb.get_srcComponent()
    assert (sys_id, comp_id) == (1, 1)

    seen: dict[str, object] = {}
    last_sp = [0.0]
    # North at 0.5 m/s and up at 1 m/s, in NED.
    velocity = (0.5, 0.0, -1.0)

    def pump(seconds: float, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() - last_sp[0] >= 0.05:
                m.mav.set_position_target_local_ned_send(
                    0, sys_id, comp_id, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
                    0, 0, 0, *velocity, 0, 0, 0, 0, 0)
                last_sp[0] = time.monotonic()
            msg = m.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            seen[msg.get_type()] = msg
            if until is not None and until(msg):
                return msg
        return None

    def command(cmd: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(3):
            m.mav.command_long_send(sys_id, comp_id, cmd, 0, *p)
            ack = pump(2.0, lambda x: x.get_type() == "COMMAND_ACK" and x.command == cmd)
            if ack is not None:
                return ack.result
        raise AssertionError(f"no COMMAND_ACK for command {cmd}")

    pump(1.0)
    start = seen["LOCAL_POSITION_NED"]
    assert abs(start.z) < 0.05, "the vehicle starts on the ground"
    assert command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0) \
        == mavlink.MAV_RESULT_ACCEPTED
    hb = pump(5.0, lambda x: x.get_type() == "HEARTBEAT" and x.custom_mode == OFFBOARD)
    assert hb is not None, "HEARTBEAT never showed OFFBOARD"
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    before = pump(1.0, lambda x: x.get_type() == "LOCAL_POSITION_NED")
    pump(3.0)
    after = seen["LOCAL_POSITION_NED"]
    dt = (after.time_boot_ms - before.time_boot_ms) / 1000.0
    assert dt > 2.0, f"only {dt} s of simulated time in 3 s at --speed 2"
    assert after.x - before.x > 0.25 * dt, f"north {after.x - before.x} m in {dt} s"
    assert before.z - after.z > 0.6 * dt, f"up {before.z - after.z} m in {dt} s"
    assert abs(after.y - before.y) < 0.2, f"east {after.y - before.y} m, commanded 0"
    assert after.vx > 0.4 and after.vz < -0.8, (after.vx, after.vz)
    assert seen["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert "SYS_STATUS" in seen and "HOME_POSITION" in seen and "ATTITUDE_QUATERNION" in seen
    # TIMESYNC, as MAVROS and MAVSDK ask it: the reply carries our stamp and
    # the autopilot's clock in ns, the clock of time_boot_ms.
    m.mav.timesync_send(0, 123456789)
    sync = pump(2.0, lambda x: x.get_type() == "TIMESYNC" and x.ts1 == 123456789)
    assert sync is not None, "no TIMESYNC reply"
    boot = seen["LOCAL_POSITION_NED"].time_boot_ms / 1000.0
    assert abs(sync.tc1 * 1e-9 - boot) < 0.5, (sync.tc1, boot)
    # Hold: AUTO.LOITER.
    assert command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3) \
        == mavlink.MAV_RESULT_ACCEPTED
    assert pump(5.0, lambda x: x.get_type() == "HEARTBEAT" and x.custom_mode == HOLD) is not None
    m.close()


def test_pymavlink_autopilot_decodes_cordon_agents_setpoints(scenario, procs):
    port = free_port()
    ap = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", dialect="common",
                                    source_system=1, source_component=1)
    agent = subprocess.Popen(
        [CORDON, "agent", str(scenario), "--id", "A1", "--mavlink", f"udpin:127.0.0.1:{port}",
         "--duration", "12"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    procs.append(agent)
    speed = 4.0
    wall0 = time.monotonic()

    def now() -> float:
        return (time.monotonic() - wall0) * speed

    target_ned = (2.0, 6.0)  # ENU (6, 2)
    pos = [0.0, 0.0, 0.0]  # NED, on the ground
    vel = [0.0, 0.0, 0.0]
    armed, mode = False, 3 << 16
    last_sp_t = -math.inf
    setpoints = []  # (autopilot t, position NED, setpoint message)
    commands = []  # (autopilot t, command, params)
    heartbeats = []
    t_prev = now()
    next_pos = next_hb = 0.0
    while agent.poll() is None:
        assert time.monotonic() - wall0 < 45, "the agent did not finish"
        msg = ap.recv_match(blocking=True, timeout=0.002)
        t = now()
        if msg is not None:
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                heartbeats.append(msg)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                setpoints.append((t, list(pos), msg))
                last_sp_t = t
                vel = [msg.vx, msg.vy, msg.vz]
            elif kind == "COMMAND_LONG":
                commands.append((t, msg.command, (msg.param1, msg.param2, msg.param3)))
                result = mavlink.MAV_RESULT_ACCEPTED
                if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    armed = msg.param1 == 1
                elif msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                    wanted = int(msg.param2) << 16 | int(msg.param3) << 24
                    if wanted == OFFBOARD and t - last_sp_t > 0.5:
                        result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                    else:
                        mode = wanted
                else:
                    result = mavlink.MAV_RESULT_UNSUPPORTED
                ap.mav.command_ack_send(msg.command, result)
        # A kinematic vehicle: in OFFBOARD it moves at the setpoint.
        dt = t - t_prev
        t_prev = t
        flying = armed and mode == OFFBOARD and t - last_sp_t < 1.0
        v = vel if flying else [0.0, 0.0, 0.0]
        for i in range(3):
            pos[i] += v[i] * dt
        pos[2] = min(pos[2], 0.0)
        if t >= next_pos:
            next_pos = t + 0.02
            ap.mav.local_position_ned_send(int(t * 1000), pos[0], pos[1], pos[2], *v)
        if t >= next_hb:
            next_hb = t + 0.5 * speed
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            ap.mav.heartbeat_send(mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_AUTOPILOT_PX4, base, mode,
                                  mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY)
            landed = mavlink.MAV_LANDED_STATE_ON_GROUND if pos[2] > -0.05 and not flying \
                else mavlink.MAV_LANDED_STATE_IN_AIR
            ap.mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)
    err = agent.stderr.read()
    assert agent.returncode == 0, err

    assert any(h.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER for h in heartbeats), "no agent heartbeat"
    assert setpoints, err
    for _, _, sp in setpoints:
        assert sp.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
        assert sp.type_mask == VELOCITY_ONLY
        assert (sp.target_system, sp.target_component) == (1, 1)
    # Setpoints first, then arm, then OFFBOARD, at the end AUTO.LOITER.
    kinds = [(c, p) for _, c, p in commands]
    arm_t = next(t for t, c, _ in commands if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert sum(1 for t, _, _ in setpoints if t < arm_t) >= 5, "arming before streaming setpoints"
    assert kinds[0] == (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0)), kinds
    assert kinds[1] == (mavlink.MAV_CMD_DO_SET_MODE, (1.0, 6.0, 0.0)), kinds
    assert kinds[-1] == (mavlink.MAV_CMD_DO_SET_MODE, (1.0, 4.0, 3.0)), kinds
    hold_t = commands[-1][0]
    assert all(t <= hold_t for t, _, _ in setpoints), "setpoints after the switch to hold"
    # Climbing first: straight up (NED z negative), no horizontal motion.
    offboard_t = commands[1][0]
    climb = [(p, sp) for t, p, sp in setpoints if t > offboard_t and p[2] > -2.0]
    assert climb, "no climb"
    for _, sp in climb:
        assert sp.vz < -0.05 and math.hypot(sp.vx, sp.vy) < 1e-6, (sp.vx, sp.vy, sp.vz)
    # Then toward the target while outside the standoff circle (3 m).
    toward = 0
    for _, p, sp in setpoints:
        r = (target_ned[0] - p[0], target_ned[1] - p[1])
        d = math.hypot(*r)
        speed_xy = math.hypot(sp.vx, sp.vy)
        if d > 3.5 and speed_xy > 0.1:
            cos = (sp.vx * r[0] + sp.vy * r[1]) / (speed_xy * d)
            assert cos > 0.95, f"setpoint ({sp.vx}, {sp.vy}) at {p} points away from the target"
            assert speed_xy <= 1.0 + 1e-6, "faster than max_speed"
            toward += 1
    assert toward > 100, f"only {toward} setpoints toward the target"
    # The law's 60 Hz in the autopilot's clock, running 4 times faster than the wall.
    law = [t for t, p, sp in setpoints if p[2] < -2.7]
    rate = (len(law) - 1) / (law[-1] - law[0])
    assert 50 < rate < 75, f"{rate} setpoints per autopilot second"
    final = math.hypot(target_ned[0] - pos[0], target_ned[1] - pos[1])
    assert final < 4.0, f"ended {final} m from the target"
    ap.close()
