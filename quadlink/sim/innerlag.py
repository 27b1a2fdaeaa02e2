"""The offline closed loop through an autopilot's inner loop: quadlink's position loop with the attitude or rates
output, as `quadlink fly` flies it, in front of a model of PX4's or ArduPilot's attitude and rate controllers,
driving the paper's plant. Floats or (N,) arrays (the batch engine), so gains can be tuned *with* the
inner-loop lag in the loop (quadlink/studies/innergains.py) instead of against the paper's attitude SMC.

The autopilot model (`InnerLoopModel`, per body axis, small-angle Euler/body-rate identification):

    attitude setpoint a_sp (attitude output)                           rate setpoint w_sp (rates output)
        shaping (ArduPilot ATC_INPUT_TC, ATC_ACCEL_R_MAX; PX4: none):
            w_t <- w_t + clip((a_sp - a_t) / tc - w_t, +-acc dt)      ArduPilot: w_t <- w_sp slewed at +-acc dt
            a_t <- a_t + dt w_t                                       PX4: w_t = w_sp
        attitude P (MC_ROLL_P / ATC_ANG_RLL_P):  w_sp = w_t + k_att (a_t - a)
    rate loop (MC_ROLLRATE_P K / ATC_RAT_RLL_P on normalized torque): angular acceleration (w_sp - w) / tau_rate,
    clipped at the body-rate limit; the torque is that times the inertia plus the gyroscopic terms (eqs 30, 35);
    the rotors follow with the plant's motor lag.

The outer loop is adapted to the *reported* response exactly as in flight (quadlink.offboard.inner.
adapt_outer_loop, from the autopilot parameters the model reports), so the offline flight differs from the
flown one only by the autopilot model, not by what quadlink does.

    ctl = make_controller("smc-inner", airframe, gains, 250.0, inner=px4_inner(), inner_output="attitude")
    simulate_batch(plant, gains, target, controller="smc-inner", inner=..., inner_output="rates")
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from quadlink.control.controller import SMCController
from quadlink.control.protocol import wrench
from quadlink.core.ops import SCALAR, wrap_angle

INNER_OUTPUTS = ("attitude", "rates")


@dataclass(frozen=True)
class InnerLoopModel:
    """One autopilot's roll/pitch/yaw inner loop (see the module docstring) and the parameters it reports."""
    name: str
    autopilot: str                          # the response model quadlink reads it with: "px4" | "ardupilot"
    params: dict = field(default_factory=dict)   # what the vehicle reports (offboard/inner.py names)
    k_att_1_s: float = 6.5                  # attitude P [1/s] roll/pitch
    k_yaw_1_s: float = 2.8
    tau_rate_s: float = 0.07                # rate loop time constant [s]
    shape_tau_s: float = 0.0                # input shaping time constant [s]; 0 = none (PX4)
    accel_max_rad_s2: float = 0.0           # shaping's angular acceleration limit; 0 = none
    rate_max_rad_s: float = math.radians(220.0)
    motor_tau_s: float = 0.02               # rotor-speed lag of the plant (SIM_MOT_TC)

    def __post_init__(self):
        for n in ("k_att_1_s", "k_yaw_1_s", "tau_rate_s", "rate_max_rad_s"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{n} must be a finite number > 0, got {v!r}")
        for n in ("shape_tau_s", "accel_max_rad_s2", "motor_tau_s"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{n} must be a finite number >= 0, got {v!r}")
        if self.autopilot not in ("px4", "ardupilot"):
            raise ValueError(f"autopilot must be px4 or ardupilot, got {self.autopilot!r}")

    def response(self, airframe):
        """The InnerResponse quadlink builds from this vehicle's reported parameters (offboard/inner.py)."""
        from quadlink.offboard.inner import response_from_params
        import dataclasses
        r = response_from_params(self.autopilot, dict(self.params), airframe)
        return dataclasses.replace(r, tau_thrust_s=max(self.motor_tau_s, 0.01))


def px4_inner(name: str = "px4", *, roll_p: float = 6.5, yaw_p: float = 2.8, rate_p: float = 0.15,
              rate_k: float = 1.0, motor_tau_s: float = 0.02, airframe=None) -> InnerLoopModel:
    """PX4 mc_att_control + mc_rate_control with these parameters (defaults: PX4's shipped ones)."""
    from quadlink.core.params import load_airframe
    af = airframe or load_airframe()
    tau_rate = af.ixx_kg_m2 / (rate_k * rate_p * af.torque_max_roll_N_m)
    return InnerLoopModel(name, "px4", {"MC_ROLL_P": roll_p, "MC_PITCH_P": roll_p, "MC_YAW_P": yaw_p,
                                        "MC_ROLLRATE_P": rate_p, "MC_ROLLRATE_K": rate_k},
                          k_att_1_s=roll_p, k_yaw_1_s=yaw_p, tau_rate_s=tau_rate, motor_tau_s=motor_tau_s)


def ardupilot_inner(name: str = "ardupilot", *, input_tc: float = 0.15, ang_p: float = 4.5,
                    rat_p: float = 0.25, accel_max_cdeg_s2: float = 110000.0, motor_tau_s: float = 0.02,
                    airframe=None) -> InnerLoopModel:
    """ArduPilot AC_AttitudeControl (input shaping, angle P with rate feed-forward) and its rate PID (rat_p:
    the OS4's ATC_RAT_RLL_P that sim-vehicle reports, 0.25; ArduPilot ships 0.135)."""
    from quadlink.core.params import load_airframe
    af = airframe or load_airframe()
    tau_rate = af.ixx_kg_m2 / (rat_p * af.torque_max_roll_N_m)
    return InnerLoopModel(name, "ardupilot", {"ATC_INPUT_TC": input_tc, "ATC_ANG_RLL_P": ang_p,
                                              "ATC_ANG_YAW_P": ang_p, "ATC_RAT_RLL_P": rat_p,
                                              "ATC_RATE_FF_ENAB": 1.0, "ATC_ACCEL_R_MAX": accel_max_cdeg_s2},
                          k_att_1_s=ang_p, k_yaw_1_s=ang_p, tau_rate_s=tau_rate, shape_tau_s=input_tc,
                          accel_max_rad_s2=math.radians(accel_max_cdeg_s2 / 100.0), motor_tau_s=motor_tau_s)


def population(airframe=None) -> tuple:
    """The inner loops the gains are tuned over: the PX4 and ArduPilot defaults (what sim-vehicle's
    personalities fly) and slower vehicles of each kind (a heavier, softer-tuned airframe: half the attitude
    gain, a slower rate loop, longer shaping, slower motors)."""
    return (px4_inner(airframe=airframe),
            ardupilot_inner(airframe=airframe),
            px4_inner("px4-slow", roll_p=4.0, rate_p=0.09, motor_tau_s=0.04, airframe=airframe),
            ardupilot_inner("ardupilot-slow", input_tc=0.25, ang_p=3.5, rat_p=0.135, accel_max_cdeg_s2=60000.0,
                            motor_tau_s=0.04, airframe=airframe))


class ThroughInnerLoop:
    """A Controller (quadlink.control.protocol, output wrench) = the SMC position loop with the attitude or
    rates output + the autopilot model, for the offline plant (sim/loop.py, batch or scalar)."""
    name = "smc-inner"

    def __init__(self, airframe, gains, rate_hz: float = 250.0, *, output: str = "wrench", ops=SCALAR,
                 coeffs=None, inner: InnerLoopModel | None = None, inner_output: str = "attitude",
                 reference: str | None = None, adapt: bool = True):
        from quadlink.offboard.inner import adapt_outer_loop
        if output != "wrench":
            raise ValueError(f"smc-inner drives the offline plant: output must be wrench, got {output!r}")
        if inner_output not in INNER_OUTPUTS:
            raise ValueError(f"inner_output must be attitude or rates, got {inner_output!r}")
        self.inner = inner if inner is not None else px4_inner(airframe=airframe)
        self.inner_output, self.ops = inner_output, ops
        self.smc = SMCController(airframe, gains, rate_hz, output=inner_output, reference=reference, ops=ops,
                                 coeffs=coeffs)
        self.c, self.dt = self.smc.c, self.smc.dt
        self.response = self.inner.response(airframe)
        self.adaptation = adapt_outer_loop(self.smc, gains, self.response, inner_output, model=adapt)
        self.internals_names = self.smc.internals_names  # type: ignore[attr-defined]  # set on the class (controller.py)
        self._zero()

    def _zero(self):
        self.a_t = [0.0, 0.0, 0.0]          # shaped attitude target [rad]
        self.w_t = [0.0, 0.0, 0.0]          # shaped rate target [rad/s]

    # the protocol ---------------------------------------------------------------------------------------
    def reset(self, state, reference) -> None:
        self.smc.reset(state, reference)
        x = state.model_view()
        self.a_t = [x[0], x[2], x[4]]
        self.w_t = [0.0 * x[1], 0.0 * x[3], 0.0 * x[5]]

    def update(self, state, reference, t_s: float):
        smc, ops, m = self.smc, self.ops, self.inner
        x = state.model_view()
        if reference is not smc._ref:
            p = reference.position_m
            smc.set_target(p[0], p[1], p[2], reference.yaw_rad)
            smc._ref = reference
        phi_d, th_d, psi_d, u1 = smc.update_position(x)
        smc.update_attitude(x, 0.0, phi_d, th_d, psi_d, u1)
        att = (x[0], x[2], x[4])
        rates = (x[1], x[3], x[5])
        kp = (m.k_att_1_s, m.k_att_1_s, m.k_yaw_1_s)
        dt = self.dt
        if self.inner_output == "attitude":
            sp = smc.attitude_ref
            w_sp = []
            for i in range(3):
                if m.shape_tau_s > 0:
                    err = wrap_angle(sp[i] - self.a_t[i], ops) if i == 2 else sp[i] - self.a_t[i]
                    self.w_t[i] = self._slew(self.w_t[i], err / m.shape_tau_s)
                    self.a_t[i] = self.a_t[i] + dt * self.w_t[i]
                    e = self.a_t[i] - att[i]
                    w_sp.append(self.w_t[i] + kp[i] * (wrap_angle(e, ops) if i == 2 else e))
                else:
                    e = sp[i] - att[i]
                    w_sp.append(kp[i] * (wrap_angle(e, ops) if i == 2 else e))
        else:
            ad = self.adaptation
            rc, e, g = smc.rate_command, smc.e, smc.gains
            ar = smc.attitude_ref
            cmd = (rc[0] + (ad.k_att_1_s - g.alpha_roll_1_s) * e[0] + rates[2] * ar[1],
                   rc[1] + (ad.k_att_1_s - g.alpha_pitch_1_s) * e[1] - rates[2] * ar[0],
                   rc[2] + (ad.k_yaw_1_s - g.alpha_yaw_1_s) * e[2])
            # ArduPilot slews the rate target at ATC_ACCEL_*_MAX; its rate input also holds the attitude the
            # target integrates, which is not modelled: with it this model overshot the (3, -2, -4) step 28 %
            # where the flown bundled ArduPilot overshoots 4 % (without it: 7 %)
            w_sp = [self._slew(self.w_t[i], cmd[i]) for i in range(3)]
            self.w_t = w_sp
        lim = m.rate_max_rad_s
        v = [(ops.clip(w_sp[i], -lim, lim) - rates[i]) / m.tau_rate_s for i in range(3)]
        c = self.c
        p, q, r = rates
        om = state.omega_rel_rad_s
        u2 = (v[0] - c.a1 * q * r - c.a2 * q * om) / c.b1
        u3 = (v[1] - c.a3 * p * r - c.a4 * p * om) / c.b2
        u4 = (v[2] - c.a5 * p * q) / c.b3
        smc.u = (u1, u2, u3, u4)
        return wrench(u1, (u2, u3, u4))

    def _slew(self, w, w_des):
        a = self.inner.accel_max_rad_s2
        if a <= 0:
            return w_des
        d = a * self.dt
        return w + self.ops.clip(w_des - w, -d, d)

    def internals(self) -> dict:
        return self.smc.internals()

    def internals_values(self) -> tuple:
        return self.smc.internals_values()


__all__ = ["InnerLoopModel", "ThroughInnerLoop", "ardupilot_inner", "population", "px4_inner", "simulate_through",
           "INNER_OUTPUTS"]


def simulate_through(inner: InnerLoopModel, inner_output: str, gains, target, duration_s: float = 12.0, *,
                     plant=None, model=None, **kw):
    """The batch engine (quadlink.sim.batch.simulate_batch) through `inner`: the plant (default the nominal
    airframe; an Airframe or Stacked) gets the inner model's motor lag, the controller believes `model`
    (default the nominal airframe)."""
    from quadlink.core.params import load_airframe
    from quadlink.sim.batch import Stacked, replace_columns, simulate_batch
    nominal = load_airframe()
    plant = plant if plant is not None else nominal
    if isinstance(plant, Stacked):
        plant = replace_columns(plant, motor_tau_s=inner.motor_tau_s)
    else:
        import dataclasses
        plant = dataclasses.replace(plant, motor_tau_s=inner.motor_tau_s)
    return simulate_batch(plant, gains, target, duration_s, model=model if model is not None else nominal,
                          controller="smc-inner", inner=inner, inner_output=inner_output, **kw)
