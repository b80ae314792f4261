"""cordon's multirotor body against RotorPy's, an implementation it did not write.

Both are given cordon's built-in quadrotor X (mass, inertia, rotor hubs and
spins, thrust and moment constants; RotorPy's allocation takes four rotors)
without aerodynamic drag, at random states; their accelerations must agree. RotorPy takes g = 9.81 m/s²
and cordon 9.80665 m/s², so the linear accelerations are compared as
specific forces (a + g e_z).
"""

import subprocess
from pathlib import Path

import numpy as np
from rotorpy.vehicles.multirotor import Multirotor
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
G_CORDON = 9.80665

ARM = 0.25
# cordon's quad X: rotor i at 45° + 90° i from the nose, spins alternating
# from counter-clockwise (+1).
HUBS = [
    (ARM * np.cos(np.pi / 4 + i * np.pi / 2), ARM * np.sin(np.pi / 4 + i * np.pi / 2), 1.0 if i % 2 == 0 else -1.0)
    for i in range(4)
]
K_F = 5.84e-6
K_M = 0.06
MASS = 1.5


def quad_params() -> dict:
    return {
        "mass": MASS,
        "Ixx": 0.029, "Iyy": 0.029, "Izz": 0.055, "Ixy": 0.0, "Iyz": 0.0, "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_radius": 0.12,
        "rotor_pos": {f"r{i + 1}": np.array([x, y, 0.0]) for i, (x, y, _) in enumerate(HUBS)},
        # RotorPy's directions are those of each rotor's reaction torque:
        # a counter-clockwise rotor yaws the body clockwise.
        "rotor_directions": np.array([-s for (_, _, s) in HUBS]),
        "rI": np.zeros(3),
        "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0,
        "k_eta": K_F,
        "k_m": K_M * K_F,
        "k_d": 0.0, "k_z": 0.0, "k_h": 0.0, "k_flap": 0.0,
        "tau_m": 0.0125,
        "rotor_speed_min": 0.0,
        "rotor_speed_max": 1100.0,
        "motor_noise_std": 0.0,
    }


def cordon_accelerations(lines: list[str]) -> np.ndarray:
    exe = ROOT / "target" / "debug" / "examples" / "body_accelerations"
    out = subprocess.run([str(exe), "quad-x"], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    return np.array([[float(x) for x in l.split()] for l in out.stdout.strip().splitlines()])


def test_body_accelerations_match_rotorpy_at_random_states():
    rng = np.random.default_rng(7)
    vehicle = Multirotor(quad_params(), aero=False)
    states, lines = [], []
    for _ in range(200):
        q = Rotation.random(random_state=rng).as_quat()  # [x, y, z, w]
        w = rng.normal(0.0, 2.0, 3)
        v = rng.normal(0.0, 3.0, 3)
        omega = rng.uniform(200.0, 1100.0, 4)
        x = rng.normal(0.0, 10.0, 3)
        states.append({"x": x, "v": v, "q": q, "w": w, "wind": np.zeros(3), "rotor_speeds": omega})
        lines.append(" ".join(repr(float(c)) for c in [*x, *v, *q, *w, *omega]))
    ours = cordon_accelerations(lines)
    for s, mine in zip(states, ours):
        theirs = vehicle.statedot(s, {"cmd_motor_speeds": s["rotor_speeds"]}, 0.0)
        f_theirs = theirs["vdot"] + np.array([0.0, 0.0, 9.81])
        f_mine = mine[:3] + np.array([0.0, 0.0, G_CORDON])
        np.testing.assert_allclose(f_mine, f_theirs, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(mine[3:], theirs["wdot"], rtol=1e-9, atol=1e-9)


def test_hover_speeds_balance_the_weight_in_both():
    """At the rotor speed that carries the quadrotor's weight on four
    rotors, both give no vertical acceleration beyond the difference of
    their g, and no angular acceleration."""
    vehicle = Multirotor(quad_params(), aero=False)
    omega = np.sqrt(MASS * 9.81 / (4 * K_F))
    s = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
         "wind": np.zeros(3), "rotor_speeds": np.full(4, omega)}
    theirs = vehicle.statedot(s, {"cmd_motor_speeds": s["rotor_speeds"]}, 0.0)
    assert abs(theirs["vdot"][2]) < 1e-9
    line = " ".join(repr(float(c)) for c in [0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, *s["rotor_speeds"]])
    mine = cordon_accelerations([line])[0]
    assert abs(mine[2] + G_CORDON - 9.81) < 1e-9
    np.testing.assert_allclose(mine[3:], theirs["wdot"], atol=1e-9)
