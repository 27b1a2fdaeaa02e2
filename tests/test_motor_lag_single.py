"""One motor, one lag: behind an autopilot inner loop the rotor speeds follow a single first-order lag whose time
constant is the airframe's motor_tau_s when it gives one (> 0), else SIM_MOT_TC (sim_vehicle.inner.motors.
plant_motor_tau_s) -- not both in series (sim_vehicle.physics adds none while the inner loop flies).

Judged by physics: a collective thrust step through the real inner loop (PX4's and ArduPilot's chains, level hover
at altitude) must move the rotor speed as 1 - exp(-t/tau): 63.2 % of the way at t = tau, 86.5 % at 2 tau. Two
20 ms lags in series reach only 1 - e^-1 (1 + 1) = 26.4 % at 20 ms, so a return of the double lag fails."""
from __future__ import annotations

import dataclasses
import math

import pytest

from quadlink.control.protocol import BodyWrench, ThrustAttitude
from quadlink.core.model import hover_state
from quadlink.core.params import load_airframe

from sim_vehicle.inner import InnerLoop
from sim_vehicle.inner.motors import plant_motor_tau_s
from sim_vehicle.physics import Physics

from inner_helpers import defaults, fly, hover_cmd

STEP_S = 0.001


def _hovering(autopilot: str, motor_tau_s: float, sim_mot_tc_s: float):
    af = dataclasses.replace(load_airframe(), motor_tau_s=motor_tau_s)
    ph = Physics(af, STEP_S)
    loop = InnerLoop(autopilot, STEP_S)
    loop.configure(defaults(af.name, sim_mot_tc=sim_mot_tc_s).__getitem__, af)
    ph.attach_inner(loop)
    ph.x = hover_state(50.0)
    ph.on_ground = ph.landed = False
    ph._still_s = 0.0
    ph.w = [af.omega_hover_rad_s] * 4
    fly(ph, lambda t: hover_cmd(loop), 0.4)          # rotors and controller settled at the hover command
    return ph, loop


def _mean_speed(ph) -> float:
    return sum(ph.w) / 4.0


def _step_fraction(ph, command, seconds: float = 0.5):
    """[(t, fraction of the way from the rotor speed before the step to the one it settles at)] after `command`."""
    w0 = _mean_speed(ph)
    speeds = []
    n = int(round(seconds / STEP_S))
    for k in range(n):
        if k % 4 == 0:
            ph.set_rotor_command(command)
        ph.step()
        speeds.append(((k + 1) * STEP_S, _mean_speed(ph)))
    w_end = speeds[-1][1]
    assert abs(w_end - w0) > 20.0, "the step must move the rotors"
    trace = [(t, (w - w0) / (w_end - w0)) for t, w in speeds]
    return trace


def _at(trace, t_s: float) -> float:
    return min(trace, key=lambda p: abs(p[0] - t_s))[1]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
@pytest.mark.parametrize("motor_tau_s, sim_mot_tc_s, expected_tau_s", [
    (0.02, 0.02, 0.02),     # the heavy OS4 of docs/history/flying-real-vehicles-sessions.md 11.11: 20 ms, not 40
    (0.0, 0.02, 0.02),      # the default OS4 (ideal airframe motors): SIM_MOT_TC governs, as before
    (0.05, 0.02, 0.05),     # the airframe's own motors win over SIM_MOT_TC
    (0.0, 0.035, 0.035),    # ... and SIM_MOT_TC is the lag when the airframe gives none
])
def test_inner_loop_thrust_step_is_one_first_order_lag(autopilot, motor_tau_s, sim_mot_tc_s, expected_tau_s):
    ph, loop = _hovering(autopilot, motor_tau_s, sim_mot_tc_s)
    up = ThrustAttitude(min(0.9, 1.5 * loop.hover) * loop.thrust_max_N, (0.0, 0.0, 0.0))
    trace = _step_fraction(ph, up)
    for n_tau in (0.5, 1.0, 2.0, 3.0):
        want = 1.0 - math.exp(-n_tau)                    # one first-order lag
        got = _at(trace, n_tau * expected_tau_s)
        assert got == pytest.approx(want, abs=0.03), (n_tau, got, want)
    two = 1.0 - math.exp(-1.0) * 2.0                     # two equal lags in series at t = tau: 0.264
    assert _at(trace, expected_tau_s) > two + 0.25


def test_actuator_output_keeps_the_airframe_lag_with_an_inner_loop_attached():
    """A BodyWrench (actuator output, onboard modes) bypasses the inner loop: the airframe's lag, once."""
    ph, loop = _hovering("px4", 0.02, 0.02)
    c = ph.c
    wrench = BodyWrench(1.4 * c.mass_kg * c.gravity_m_s2, (0.0, 0.0, 0.0))
    trace = _step_fraction(ph, wrench)
    assert not loop.active
    assert _at(trace, 0.02) == pytest.approx(1.0 - math.exp(-1.0), abs=0.03)
    assert _at(trace, 0.04) == pytest.approx(1.0 - math.exp(-2.0), abs=0.03)


def test_plant_motor_tau_rule():
    assert plant_motor_tau_s(0.02, 0.05) == 0.02
    assert plant_motor_tau_s(0.0, 0.05) == 0.05
