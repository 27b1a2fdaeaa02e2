"""Vehicle physics: quadlink.core.model.rk4_step at a fixed step (1 kHz) plus what a flying vehicle needs.

The equations live in quadlink.core.model (eqs 15-21, corrected); this module only adds, around each step:
- first-order motor lag  w' = (w_cmd - w) / tau  (exact discretisation; tau = 0 is ideal motors); while an
  autopilot inner loop flies, its plant motors carry the lag instead (sim_vehicle.inner.motors, one lag only);
- wind: constant NED wind plus seeded gusts (first-order filtered noise), passed to the model, which applies
  it through the airframe's linear_drag_N_s_m (0 in the paper: then wind has no effect; set SIM_DRAG);
- ground contact at z = 0 (home altitude): no sinking (z clamped), no bouncing (vertical speed into the
  ground removed); while the thrust cannot lift the vehicle it sits level and still (friction);
- landed detection: in contact and still for `landed_after_s`;
- specific force (what an IMU measures) from the velocity change over the step, for HIGHRES_IMU;
- optional sensor noise, applied to measurements only, never to the true state (seeded, off by default);
- a crash guard: body rates beyond 200 rad/s, positions beyond 100 km or NaN put the vehicle back on the
  ground (at rest, rotors stopped) and set `crashed`, so no input can make the simulation produce NaN.
- optionally an autopilot's own inner loop (sim_vehicle.inner, `attach_inner`): then attitude/rate commands
  (ThrustAttitude / ThrustRates) are tracked by it every physics step, and a BodyWrench (onboard modes, the
  actuator output) is mixed with quadlink.core.mixer exactly as sim_vehicle.modes does without it; while the
  inner loop flies, the plant integrates rigid-body kinematics (`inner_kinematics`, quadlink.core.kinematics;
  sim-vehicle --kinematics), otherwise the paper's (`kinematics`).
Paper frame throughout (world NWU z up, body FLU); telemetry converts through quadlink.core.frames.
"""
from __future__ import annotations

import dataclasses
import math
import random
from operator import mul as _mul

from quadlink.control.protocol import BodyWrench, ThrustAttitude, ThrustRates
from quadlink.core.frames import paper_from_ned
from quadlink.core.kinematics import check as check_kinematics
from quadlink.core.mixer import mix
from quadlink.core.model import (PHI, PSI, P, Q, R, THETA, VX, VY, VZ, X, Y, Z, accel_of, coefficients, hover_state,
                                 rk4_steps_with)
from quadlink.core.params import Airframe

FORCE_EPS = 1e-6
_CALM = (0.0, 0.0, 0.0)
_PI = math.pi
MAX_RATE = 200.0            # rad/s: beyond this the vehicle is considered destroyed
MAX_POS = 100_000.0         # m


class Physics:
    own_inner_loop = False      # attitude/rate setpoints are tracked by modes' SMC (sim_vehicle.backend)

    def __init__(self, airframe: Airframe, step_s: float = 0.001, seed: int = 0):
        self.step_s = step_s
        self.rng = random.Random(seed)
        self.noise_rng = random.Random(seed + 1)
        self.wind_ned = (0.0, 0.0, 0.0)     # mean wind [m/s] NED
        self.gust_std = 0.0                 # gust standard deviation [m/s] per axis
        self.gust_tau_s = 2.0
        self._gust = [0.0, 0.0, 0.0]        # paper frame
        self.noise = 0.0                    # 0 = off, 1 = nominal sensor noise
        self.landed_after_s = 0.3
        self.x = hover_state()
        self.w = [0.0] * 4                  # actual rotor speeds [rad/s]
        self.w_cmd = [0.0] * 4
        self.t = 0.0
        self.on_ground = True
        self.landed = True
        self._still_s = self.landed_after_s
        self.accel_paper = (0.0, 0.0, 0.0)  # last step's world acceleration [m/s^2]
        self.crashed = False                # set by step() when the state left the model's domain
        self.inner = None                   # sim_vehicle.inner.InnerLoop when an autopilot inner loop is attached
        self.kinematics = "paper"           # quadlink.core.kinematics: paper (eq 21) | rigid, while no inner loop flies
        self.inner_kinematics = "rigid"     # the same while the autopilot's inner loop flies (attach_inner)
        self.history = None                 # deque of (t_us, x, accel) per step, kept for sim_vehicle.estimator
        self._accel_key = (None, None, None)  # (w, wind, coefficients) the cached eq (21) rows were built for
        self._accel = None
        self.set_airframe(airframe)

    def attach_inner(self, inner, kinematics: str = "rigid") -> None:
        """Track attitude/rate commands with `inner` (sim_vehicle.inner.InnerLoop) from now on.

        An autopilot's inner loop is a rigid-body controller (its rates are body rates): while it flies (attitude /
        rate setpoints) the plant integrates `kinematics` (rigid by default, as a real vehicle). What the paper's
        controllers fly -- a BodyWrench (the actuator output, the onboard modes) -- keeps `self.kinematics` (the
        paper's, unless sim-vehicle --kinematics says otherwise): the actuator output stays the paper's twin."""
        self.inner_kinematics = check_kinematics(kinematics)
        self.inner = inner
        self.own_inner_loop = True          # modes sends ThrustAttitude / ThrustRates / BodyWrench (backend.py)

    def set_kinematics(self, kinematics: str) -> None:
        """paper | rigid while no inner loop flies (quadlink.core.kinematics; ValueError names the choices)."""
        self.kinematics = check_kinematics(kinematics)

    def reset_on_ground(self, x_m: float, y_m: float, psi_rad: float) -> None:
        """Put the vehicle at rest on the ground (rotors stopped) at (x, y), heading psi."""
        ok = all(math.isfinite(v) and abs(v) < MAX_POS for v in (x_m, y_m, psi_rad))
        self.x = hover_state(0.0, x_m if ok else 0.0, y_m if ok else 0.0, psi_rad if ok else 0.0)
        self.w = [0.0] * 4
        self.w_cmd = [0.0] * 4
        self.on_ground = self.landed = True
        self._still_s = self.landed_after_s
        self.accel_paper = (0.0, 0.0, 0.0)
        if self.inner is not None:
            self.inner.active = False

    def set_airframe(self, af: Airframe, drag_N_s_m: float | None = None) -> None:
        self.airframe = af
        c = coefficients(af)
        if drag_N_s_m is not None:
            c = dataclasses.replace(c, linear_drag_N_s_m=drag_N_s_m)
        self.c = c
        self.motor_tau_s = af.motor_tau_s
        self._lag = 1.0 - math.exp(-self.step_s / af.motor_tau_s) if af.motor_tau_s > 0 else 1.0

    def set_rotor_command(self, w) -> None:
        """Rotor speeds [rad/s] x4; with an inner loop attached also ThrustAttitude / ThrustRates (tracked by
        it) or a BodyWrench (mixed here)."""
        inner = self.inner
        if inner is not None:
            if isinstance(w, (ThrustAttitude, ThrustRates)):
                vec = w.attitude_rad if isinstance(w, ThrustAttitude) else w.rates_rad_s
                if all(math.isfinite(v) for v in (w.thrust_N, *vec)):
                    inner.set_command(w, self)
                    return
                w = (0.0, 0.0, 0.0, 0.0)          # never hand NaN to the inner loop
            inner.active = False
            if isinstance(w, BodyWrench):
                w = mix(w.thrust_N, w.torque_N_m[0], w.torque_N_m[1], w.torque_N_m[2], self.c)
        wm = self.c.omega_max_rad_s
        self.w_cmd = [0.0 if not (v == v) else (0.0 if v < 0.0 else wm if v > wm else float(v)) for v in w]

    def set_rotor_command_speeds(self, w) -> None:
        wm = self.c.omega_max_rad_s
        self.w_cmd = [0.0 if not (v == v) else (0.0 if v < 0.0 else wm if v > wm else float(v)) for v in w]

    @property
    def omega_rel(self) -> float:
        w = self.w
        return w[1] + w[3] - w[0] - w[2]        # errata E9, as in quadlink.core.model.rotor_inputs

    @property
    def thrust_N(self) -> float:
        w = self.w
        return self.c.thrust_coeff_N_s2 * sum(map(_mul, w, w))

    def _wind_paper(self):
        n, e, d = self.wind_ned
        base = paper_from_ned((n, e, d))       # NED -> NWU (quadlink.core.frames mapping A)
        if self.gust_std > 0.0:
            a = self.step_s / self.gust_tau_s
            k = self.gust_std * math.sqrt(2.0 * a)
            g = self._gust
            for i in range(3):
                g[i] += -a * g[i] + k * self.rng.gauss(0.0, 1.0)
            return (base[0] + g[0], base[1] + g[1], base[2] + g[2])
        return base

    def step(self) -> None:
        """Advance one physics step."""
        h = self.step_s
        inner = self.inner
        kin = self.kinematics
        lag = self._lag
        if inner is not None and inner.active:
            # the inner loop's plant motors already lag the rotors (motors.plant_motor_tau_s: the airframe's
            # motor_tau_s, else SIM_MOT_TC): one motor, one lag -- none here on top
            self.set_rotor_command_speeds(inner.step(self))
            kin = self.inner_kinematics
            lag = 1.0
        if lag < 1.0:
            (a0, a1, a2, a3), (b0, b1, b2, b3) = self.w, self.w_cmd
            self.w = w = [a0 + lag * (b0 - a0), a1 + lag * (b1 - a1), a2 + lag * (b2 - a2), a3 + lag * (b3 - a3)]
        else:
            self.w = w = list(self.w_cmd)
        x0 = self.x
        wind = self._wind_paper() if (self.gust_std > 0.0 or self.wind_ned != _CALM) else _CALM
        c = self.c
        key = self._accel_key
        if w != key[0] or wind != key[1] or c is not key[2]:
            # eqs (19)-(20) for these rotor speeds: built once while they are held (ideal motors, a control
            # period of physics steps), as rk4_steps builds them once for its n steps
            self._accel = accel_of(w, c, wind)
            self._accel_key = (list(w), wind, c)           # a copy: the key must not change with w
        x = rk4_steps_with(x0, self._accel, h, 1, kin)
        self.t += h
        phi, p, th, q, psi, r, z, vz, xx, vx, y, vy = x        # read once (locals: the checks below are hot)
        if not (-MAX_RATE < p < MAX_RATE and -MAX_RATE < q < MAX_RATE and -MAX_RATE < r < MAX_RATE
                and -MAX_POS < z < MAX_POS and -MAX_POS < xx < MAX_POS and -MAX_POS < y < MAX_POS):
            # tumbling out of any sense (also catches NaN: comparisons are False): the model is outside its
            # validity; the vehicle reports a crash and is put back on the ground where it was
            self.crashed = True
            self.reset_on_ground(x0[X], x0[Y], x0[PSI])
            return
        # keep Euler angles in (-pi, pi]; the model uses them via sin/cos only
        if not (-_PI < phi <= _PI and -_PI < th <= _PI and -_PI < psi <= _PI):
            for i in (PHI, THETA, PSI):
                a = x[i]
                if a > _PI or a <= -_PI:
                    x[i] = math.atan2(math.sin(a), math.cos(a))
        if z <= 0.0:
            # ground contact
            x[Z] = 0.0
            if x[VZ] < 0.0:
                x[VZ] = 0.0
            c = self.c
            lift = self.thrust_N * math.cos(x[PHI]) * math.cos(x[THETA])
            if lift <= c.mass_kg * c.gravity_m_s2 + FORCE_EPS:
                # sits on the ground: level, still, heading kept
                x[VX] = x[VY] = x[VZ] = 0.0
                x[PHI] = x[THETA] = 0.0
                x[P] = x[Q] = x[R] = 0.0
            self.on_ground = True
            vz, vx, vy = x[VZ], x[VX], x[VY]
            if abs(vz) < 0.05 and abs(vx) < 0.2 and abs(vy) < 0.2:
                self._still_s += h
            else:
                self._still_s = 0.0
        else:
            self.on_ground = False
            self._still_s = 0.0
        self.landed = self._still_s >= self.landed_after_s
        self.accel_paper = ((vx - x0[VX]) / h, (vy - x0[VY]) / h, (vz - x0[VZ]) / h)
        self.x = x
        if self.history is not None:
            self.history.append((int(round(self.t * 1e6)), tuple(x), self.accel_paper))

    # ------------------------------------------------------------------ measurements
    def specific_force_body_flu(self, x=None, accel_paper=None):
        """Accelerometer reading in the body frame FLU [m/s^2]: R^T (a - g_vec), g_vec = (0, 0, -g); of the
        current state, or of (x, accel_paper) if given (sim_vehicle.estimator's delayed sample)."""
        ax, ay, az = self.accel_paper if accel_paper is None else accel_paper
        az += self.c.gravity_m_s2
        x = self.x if x is None else x
        sphi, cphi = math.sin(x[PHI]), math.cos(x[PHI])
        sth, cth = math.sin(x[THETA]), math.cos(x[THETA])
        sps, cps = math.sin(x[PSI]), math.cos(x[PSI])
        # R = Rz(psi) Ry(theta) Rx(phi); body = R^T world
        r00, r01, r02 = cps * cth, cps * sth * sphi - sps * cphi, cps * sth * cphi + sps * sphi
        r10, r11, r12 = sps * cth, sps * sth * sphi + cps * cphi, sps * sth * cphi - cps * sphi
        r20, r21, r22 = -sth, cth * sphi, cth * cphi
        return (r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az, r02 * ax + r12 * ay + r22 * az)

    def noisy(self, value: float, std: float) -> float:
        if self.noise <= 0.0:
            return value
        return value + self.noise * std * self.noise_rng.gauss(0.0, 1.0)

    def position(self):
        return self.x[X], self.x[Y], self.x[Z]
