"""`sim-vehicle --physics rotorpy`: RotorPy's Multirotor and its low-level controllers behind sim_vehicle.

Physics by physics: the hover equilibrium of the backend with each command kind, the ENU <-> paper frame
converter (round trip, and against scipy's rotations), a pure NED yaw-rate setpoint turning the vehicle
clockwise seen from above, a nose-down pitch accelerating along the heading (North, then East); and one real
flight over UDP: `sim-vehicle --physics rotorpy --autopilot px4` + `quadlink fly --output attitude`.
RotorPy is in the `test` extra, so in CI these run; they skip only where it is not installed.
"""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="RotorPy not installed: pip install 'quadlink[rotorpy]' (in the test extra)")

from quadlink.control.protocol import BodyWrench, ThrustAttitude, ThrustRates  # noqa: E402
from quadlink.core import actuator, frames  # noqa: E402
from quadlink.core.model import PHI, PSI, THETA, VX, VY, VZ, X, Y, Z, hover_state  # noqa: E402
from sim_vehicle import backend  # noqa: E402
from sim_vehicle.physics_rotorpy import RotorPyPhysics, airframe_from_rotorpy, available_vehicles  # noqa: E402
from sim_vehicle.vehicle import Config  # noqa: E402

STEP_S = 0.001                     # the physics step (1 kHz): RotorPy's inner loop rate


def _vehicle(name="hummingbird", airborne_z_m=5.0, psi_rad=0.3):
    """A RotorPy vehicle at rest in the air (rotors at hover speed), as the backend builds it."""
    cfg = Config(physics="rotorpy", rotorpy_vehicle=name)
    af = backend.default_airframe(cfg)
    ph = backend.make_physics(cfg, af, backend.physics_hz(cfg) and 1.0 / backend.physics_hz(cfg))
    ph.set_state(hover_state(airborne_z_m, 1.0, -2.0, psi_rad), (af.omega_hover_rad_s,) * 4)
    return ph, af


def _run(ph, cmd, seconds):
    for _ in range(int(round(seconds / ph.step_s))):
        ph.set_rotor_command(cmd)
        ph.step()


# ---------------------------------------------------------------------------------------------- the seam
def test_backend_selects_the_plant():
    paper = Config()
    assert backend.physics_hz(paper) == paper.physics_hz
    assert not backend.make_physics(paper, backend.default_airframe(paper), 0.001).own_inner_loop
    cfg = Config(physics="rotorpy", rate_hz=250.0)
    assert backend.physics_hz(cfg) == 1000.0
    ph = backend.make_physics(cfg, backend.default_airframe(cfg), STEP_S)
    assert isinstance(ph, RotorPyPhysics) and ph.own_inner_loop and ph.on_ground
    with pytest.raises(ValueError, match="--physics must be one of paper, rotorpy, got 'bullet'"):
        backend.check("bullet")
    with pytest.raises(ValueError, match="--rotorpy-vehicle must be one of .*got 'nope'"):
        backend.validate("rotorpy", "nope", None)
    with pytest.raises(ValueError, match="--airframe 'x.toml' is for --physics paper"):
        backend.validate("rotorpy", "hummingbird", "x.toml")
    assert backend.physics_hz(Config(physics="rotorpy", rotorpy_hz=250.0)) == 250.0      # --rotorpy-hz
    with pytest.raises(ValueError, match=r"--rotorpy-hz must be in --rate-hz \(250\)..1000, got 100"):
        backend.validate("rotorpy", "hummingbird", None, (), 100.0, 250.0)
    with pytest.raises(ValueError, match="--rotorpy-hz needs --physics rotorpy"):
        backend.validate("paper", "hummingbird", None, (), 250.0)


@pytest.mark.parametrize("name", available_vehicles())
def test_airframe_is_the_rotorpy_vehicle(name):
    """Hover throttle (reported as MPC_THR_HOVER / MOT_THST_HOVER) = m g / (4 k_eta w_max^2) of RotorPy's params,
    and the normalized thrust at that throttle is the weight: `quadlink fly` hovers with what it reads."""
    import importlib
    qp = importlib.import_module(f"rotorpy.vehicles.{name}_params").quad_params
    af = airframe_from_rotorpy(name)
    assert af.mass_kg == qp["mass"] and af.thrust_coeff_N_s2 == qp["k_eta"]
    assert af.hover_throttle == pytest.approx(qp["mass"] * 9.81 / (4 * qp["k_eta"] * qp["rotor_speed_max"] ** 2))
    assert actuator.normalized_to_thrust(af.hover_throttle, af) == pytest.approx(af.weight_N)


# ---------------------------------------------------------------------------------------------- frames
def test_frame_converter_round_trip_and_against_scipy():
    from scipy.spatial.transform import Rotation       # a RotorPy dependency; here, not at collection (~0.25 s of
    rng = random.Random(3)                             # CPU in every xdist worker, which all collect this module)
    enu_to_nwu = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for _ in range(200):
        x = [rng.uniform(-3, 3) for _ in range(12)]
        x[PHI], x[THETA] = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2)
        x[PSI] = rng.uniform(-math.pi + 1e-6, math.pi)
        pos, vel, q, rates = frames.rotorpy_from_paper_state(x)
        back = frames.paper_state_from_rotorpy(pos, vel, q, rates)
        assert np.allclose(back, x, atol=1e-9), (x, back)
        # independent check: the attitude as a matrix, R_nwu = M R_enu, positions v_nwu = M v_enu
        r_paper = Rotation.from_euler("ZYX", [x[PSI], x[THETA], x[PHI]]).as_matrix()
        assert np.allclose(enu_to_nwu @ Rotation.from_quat(q).as_matrix(), r_paper, atol=1e-9)
        assert np.allclose(enu_to_nwu @ np.array(pos), (x[X], x[Y], x[Z]))
    # RotorPy's yaw 0 faces East (ENU x): that is the paper's psi = -90 deg and NED yaw +90 deg
    s = frames.paper_state_from_rotorpy((0, 0, 0), (1.0, 0, 0), (0, 0, 0, 1.0), (0, 0, 0))
    assert s[PSI] == pytest.approx(-math.pi / 2) and s[VY] == pytest.approx(-1.0)
    assert frames.ned_from_paper_state(s)["euler_ned_rad"][2] == pytest.approx(math.pi / 2)
    assert frames.ned_from_paper_state(s)["vel_ned_m_s"] == pytest.approx((0.0, 1.0, 0.0))


# ---------------------------------------------------------------------------------------------- physics
@pytest.mark.slow          # > ~2 s of CPU: `make check` skips it, `make test` runs it
@pytest.mark.parametrize("kind", ["attitude", "rates", "wrench"])
def test_hover_is_an_equilibrium(kind):
    """At rest in the air with hover rotor speeds, the weight as thrust and a level/zero command, RotorPy's
    vehicle (aerodynamics on: no airspeed, no aero force) stays put: 1 s within 1 um and 1 urad."""
    ph, af = _vehicle()
    x0 = list(ph.x)
    cmd = {"attitude": ThrustAttitude(af.weight_N, (0.0, 0.0, x0[PSI])),
           "rates": ThrustRates(af.weight_N, (0.0, 0.0, 0.0)),
           "wrench": BodyWrench(af.weight_N, (0.0, 0.0, 0.0))}[kind]
    _run(ph, cmd, 1.0)
    assert not ph.crashed and not ph.on_ground
    assert np.allclose(ph.x, x0, atol=1e-6), np.array(ph.x) - np.array(x0)
    assert np.allclose(ph.w, af.omega_hover_rad_s, rtol=1e-6)
    assert ph.thrust_N == pytest.approx(af.weight_N, rel=1e-6)


def test_pure_ned_yaw_rate_turns_clockwise_seen_from_above():
    """SET_ATTITUDE_TARGET body yaw rate +0.5 rad/s (FRD: clockwise seen from above) -> the NED yaw increases,
    and nothing else moves (RotorPy's rate controller, converted at quadlink.core.frames)."""
    ph, af = _vehicle(psi_rad=0.0)
    yaw0 = frames.ned_from_paper_state(ph.x)["euler_ned_rad"][2]
    rates = frames.flip_vec((0.0, 0.0, 0.5))                  # FRD -> FLU: the one boundary
    _run(ph, ThrustRates(af.weight_N, rates), 1.5)
    ned = frames.ned_from_paper_state(ph.x)
    assert ned["rates_frd_rad_s"][2] > 0.1
    assert ned["euler_ned_rad"][2] - yaw0 > 0.1
    assert max(abs(ned["euler_ned_rad"][0]), abs(ned["euler_ned_rad"][1])) < 1e-6
    assert abs(ph.x[VZ]) < 1e-3 and math.hypot(ph.x[VX], ph.x[VY]) < 1e-6


@pytest.mark.parametrize("yaw_ned_deg,axis", [(0.0, 0), (90.0, 1)])
def test_nose_down_pitch_accelerates_along_the_heading(yaw_ned_deg, axis):
    """NED pitch -0.1 rad (nose down) at heading 0 accelerates North, at heading 90 deg East (RotorPy's attitude
    controller tracks the quaternion converted at the one boundary)."""
    yaw_ned = math.radians(yaw_ned_deg)
    ph, af = _vehicle(psi_rad=-yaw_ned)
    att = frames.quat_to_euler(frames.flip_quat(frames.euler_to_quat(0.0, -0.1, yaw_ned)))
    _run(ph, ThrustAttitude(af.weight_N / math.cos(0.1), att), 1.0)
    vel = frames.ned_from_paper_state(ph.x)["vel_ned_m_s"]
    assert vel[axis] > 0.3, vel                           # ~ g tan(0.1) ~ 1 m/s^2 for most of the second
    assert abs(vel[1 - axis]) < 0.05 * vel[axis], vel
    assert abs(vel[2]) < 0.1 * vel[axis], vel


def test_ground_start_and_crash_guard():
    """On the ground it stays there at idle; NaN commands never reach the integrator."""
    cfg = Config(physics="rotorpy")
    af = backend.default_airframe(cfg)
    ph = backend.make_physics(cfg, af, STEP_S)
    _run(ph, (0.2 * af.omega_hover_rad_s,) * 4, 0.5)
    assert ph.on_ground and ph.landed and ph.x[Z] == 0.0
    _run(ph, ThrustAttitude(float("nan"), (0.0, 0.0, 0.0)), 0.1)
    assert ph.on_ground and all(math.isfinite(v) for v in ph.x)


def test_rotorpy_param_overrides_the_low_level_gain():
    """--rotorpy-param k_w=20: RotorPy's rate loop (wdot = -k_w (w - w_cmd)) answers a yaw-rate step with the
    time constant 1/k_w: 86 % of the step after 2/k_w = 0.1 s; with the hummingbird's own k_w = 1, 10 %."""
    assert backend.parse_rotorpy_params(["k_w=20", "kp_att=600"]) == (("k_w", 20.0), ("kp_att", 600.0))
    for bad, msg in ((["k_w"], "NAME=NUMBER"), (["k_w=x"], "NAME=NUMBER")):
        with pytest.raises(ValueError, match=msg):
            backend.parse_rotorpy_params(bad)
    with pytest.raises(ValueError, match="'k_q' is not a RotorPy parameter of hummingbird"):
        backend.validate("rotorpy", "hummingbird", None, (("k_q", 1.0),))
    with pytest.raises(ValueError, match="k_w must be a finite number >= 0, got -1.0"):
        backend.validate("rotorpy", "hummingbird", None, (("k_w", -1.0),))
    with pytest.raises(ValueError, match="--rotorpy-param needs --physics rotorpy"):
        backend.validate("paper", "hummingbird", None, (("k_w", 1.0),))
    reached = {}
    for k_w in (None, 20.0):
        cfg = Config(physics="rotorpy", rotorpy_params=() if k_w is None else (("k_w", k_w),))
        af = backend.default_airframe(cfg)
        ph = backend.make_physics(cfg, af, STEP_S)
        ph.set_state(hover_state(5.0, 0.0, 0.0, 0.0), (af.omega_hover_rad_s,) * 4)
        _run(ph, ThrustRates(af.weight_N, (0.0, 0.0, 1.0)), 0.1)
        reached[k_w] = ph.x[5]                              # paper r [rad/s]
    assert reached[None] == pytest.approx(1.0 - math.exp(-0.1), abs=0.02)
    assert reached[20.0] == pytest.approx(1.0 - math.exp(-2.0), abs=0.03)


def test_latency_option_reports_the_rotorpy_state_that_old():
    """--latency-ms 20 on the RotorPy plant: the estimator reports the state of 20 ms ago (the plant records its
    per-step history as the paper plant does): during a free fall from hover, the reported altitude is the one
    the vehicle had 20 ms earlier."""
    from sim_vehicle.estimator import Estimator
    ph, af = _vehicle()
    est = Estimator(ph, latency_ms=20.0)
    z_at = {}
    for i in range(200):                              # 0.2 s with the rotors stopped: z falls ~0.2 m
        ph.set_rotor_command((0.0, 0.0, 0.0, 0.0))
        ph.step()
        z_at[i + 1] = ph.x[Z]
    x, _acc = est.state(200_000)
    assert x[Z] == pytest.approx(z_at[180], abs=1e-12)
    assert z_at[180] - z_at[200] > 0.03                # the 20 ms are visible


# ---------------------------------------------------------------------------------------------- a real flight
FLIGHT_NED = (2.0, -1.0, -2.0)          # a small step, NED [m]; paper frame (2, 1, 2)


def _fly_step(tmp_path, autopilot, output, vehicle_extra=(), fly_extra=(), hover_param="MPC_THR_HOVER",
              settle_factor=3.0):
    """Fly FLIGHT_NED with `quadlink fly` against `sim-vehicle --physics rotorpy` (lockstep) and judge it on the
    vehicle's own state log, in vehicle time: into a 0.1 m ball around the target for good within settle_factor x
    the offline `quadlink simulate` settling of the same step, overshoot along the step < 15 %, then landed and disarmed."""
    from flyhelpers import Flight
    from quadlink.analysis import metrics
    from quadlink.core.params import load_airframe, load_gains
    from quadlink.sim.closedloop import simulate
    n, e, d = FLIGHT_NED
    target = np.array(frames.flip_vec(FLIGHT_NED))       # paper (x N, y W, z up), relative to the start (origin)
    # --stale-s 2: RotorPy's physics is the costliest vehicle step of the suite, and on a loaded CI machine one
    # lockstep frame took > 0.5 s of wall time (the vehicle's clock waits: nothing flies meanwhile); the 0.5 s
    # limit itself is tested in test_fly_faults / test_faults
    fly_extra = ("--frame", "ned", "--target", str(n), str(e), str(d), "--stale-s", "2") + tuple(fly_extra)
    with Flight(tmp_path, autopilot, output, fly_extra=fly_extra,
                vehicle_extra=("--physics", "rotorpy") + tuple(vehicle_extra)) as f:
        rc = f.wait()
        err = f.err.text()
        assert rc == 0, f"exit {rc}\n{err}"
    assert "flight complete" in f.out.text()
    assert f"{hover_param} = 0.0978" in err            # the hummingbird's m g / (4 k_eta w_max^2), read by fly
    rows = f.vehicle_rows()
    assert float(rows[-1][3 + Z]) < 0.05 and rows[-1][2] == "0", rows[-1]         # landed, disarmed
    mode = "OFFBOARD" if autopilot == "px4" else "GUIDED"
    off = [r for r in rows if r[1] == mode]
    assert off and any(r[1] == "LAND" for r in rows)
    t = np.array([int(r[0]) for r in off]) * 1e-6
    xs = np.array([[float(r[3 + X]), float(r[3 + Y]), float(r[3 + Z])] for r in off])
    dist = np.linalg.norm(xs - target, axis=1)
    assert dist[-1] <= 0.1, f"not at the target when the hold ended: {dist[-1]:.3f} m"
    outside = np.nonzero(dist > 0.1)[0]
    t_in = t[outside[-1] + 1] - t[0] if len(outside) else 0.0
    offline = metrics.sim_metrics(simulate(load_airframe(), load_gains(), tuple(target), 15.0))
    bound = settle_factor * max(offline[ax]["settling_time_s"] for ax in "xyz")
    assert t_in <= bound, f"inside 0.1 m of the target for good only after {t_in:.2f} s (bound {bound:.2f} s)"
    progress = xs @ (target / np.linalg.norm(target))
    assert progress.max() <= 1.15 * np.linalg.norm(target), f"overshoot {progress.max():.2f} m along the step"


def test_px4_attitude_flight_over_udp(tmp_path):
    """`sim-vehicle --physics rotorpy --autopilot px4` (defaults: hummingbird, RotorPy at 1 kHz) + `quadlink fly
    --output attitude` over loopback UDP: RotorPy's attitude controller between quadlink and the rotors."""
    _fly_step(tmp_path, "px4", "attitude")


def test_ardupilot_rates_flight_over_udp(tmp_path):
    """The other personality and output: ArduPilot (GUID_OPTIONS=8: thrust is thrust, MOT_THST_HOVER) + `--output
    rates` through RotorPy's rate loop with k_w = 20 (the hummingbird ships 1: 22 % overshoot), RotorPy stepped
    once per control period (--rotorpy-hz 250). The vehicle reports RPY_K_W = 20 and quadlink models RotorPy's rate
    loop (time constant 1/k_w = 50 ms) and attitude PD, not ArduPilot's; the bound stays 4.5x (measured 4.72 s into
    the 0.1 m ball, 3.2x offline, when quadlink still modelled ArduPilot's ATC_INPUT_TC shaping)."""
    _fly_step(tmp_path, "ardupilot", "rates", ("--rotorpy-param", "k_w=20", "--rotorpy-hz", "250"),
              ("--param", "GUID_OPTIONS=8"), "MOT_THST_HOVER", settle_factor=4.5)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_the_vehicle_reports_rotorpy_gains_not_an_autopilots(autopilot):
    """A RotorPy vehicle runs RotorPy's controllers, not PX4's or ArduPilot's: its parameter table shows RPY_KP_ATT,
    RPY_KD_ATT, RPY_K_W (the gains RotorPy runs with, --rotorpy-param applied) and none of the MC_* / ATC_* inner-
    loop parameters; quadlink's inner-loop model reads them and models RotorPy's response: the attitude PD
    w' = -kp e - kd w as its first-order equivalent kd / kp (hummingbird 544 / 46.64: 86 ms, not PX4's 154 ms),
    the rate loop as 1 / k_w (the hummingbird ships k_w = 1: a 1 s rate loop, which is what quadlink must know)."""
    from quadlink.core.params import load_gains
    from quadlink.offboard import inner
    from sim_vehicle.params import ParamTable
    from sim_vehicle.personality import personality
    for over, k_w in (((), 1.0), ((("k_w", 20.0),), 20.0)):
        cfg = Config(physics="rotorpy", rotorpy_params=over)
        af = backend.default_airframe(cfg)
        ph = backend.make_physics(cfg, af, STEP_S)
        assert ph.low_level_gains() == {"kp_att": 544.0, "kd_att": 46.64, "k_w": k_w}
        table = ParamTable(personality(autopilot), af, load_gains())
        assert "RPY_K_W" not in table.by_name          # the paper plant shows the autopilot's inner-loop names
        table.use_own_inner_loop(ph.low_level_gains())
        names = set(table.by_name)
        assert {"RPY_KP_ATT", "RPY_KD_ATT", "RPY_K_W"} <= names
        assert not names & {"MC_ROLL_P", "MC_ROLLRATE_P", "MC_YAWRATE_MAX", "ATC_ANG_RLL_P", "ATC_INPUT_TC",
                            "ATC_ANGLE_BOOST", "ATC_ACCEL_Y_MAX", "THR_MDL_FAC", "MOT_THST_EXPO"}
        values = {n: table.wire(table.by_name[n])[0] for n in inner.ROTORPY_NAMES}
        assert values["RPY_K_W"] == k_w and table.by_name["RPY_K_W"].readonly
        model = "px4" if autopilot == "px4" else "ardupilot"
        resp = inner.response_from_params(model, values, af)
        assert resp.kind == "rotorpy"
        assert resp.tau_att_s == pytest.approx(46.64 / 544.0) and resp.tau_rate_s == pytest.approx(1.0 / k_w)
        assert all(resp.sources[n] == "vehicle" for n in inner.ROTORPY_NAMES)


def test_thrust_above_weight_lifts_off_at_once():
    """From rest on the ground (rotors at hover speed) with the collective thrust 1.3 x the weight (level, no torque,
    aerodynamics off) the vehicle climbs from the first step as z = a (t - tau_m)^2 / 2, v_z = a (t - tau_m),
    a = 0.3 g (the rotors reach the new speed with RotorPy's first-order tau_m = 5 ms) -- not pinned at z = 0 until
    v_z > 1 m/s by RotorPy's ground clamp at our 1 ms step (before: z = 0 at 0.3 s with v_z = 0.87 m/s)."""
    cfg = Config(physics="rotorpy")
    af = backend.default_airframe(cfg)
    ph = backend.make_physics(cfg, af, STEP_S)
    ph.aero = False
    ph.set_airframe(af)                                  # rebuilt without RotorPy's drag
    ph.set_state(hover_state(0.0, 0.0, 0.0, 0.0), (af.omega_hover_rad_s,) * 4)
    t = 0.3
    _run(ph, BodyWrench(1.3 * af.weight_N, (0.0, 0.0, 0.0)), t)
    a, tau = 0.3 * af.gravity_m_s2, af.motor_tau_s
    assert ph.x[VZ] == pytest.approx(a * (t - tau), rel=0.02)
    assert ph.x[Z] == pytest.approx(0.5 * a * (t - tau) ** 2, rel=0.02)
    assert not ph.on_ground
