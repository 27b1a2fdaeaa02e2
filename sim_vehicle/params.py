"""The parameter table: every setting the vehicle really uses, with PX4 / ArduPilot names and units.

Each entry has an internal key (SI units), the name each personality shows (None = not shown there), a
per-personality scale (ArduPilot keeps some values in cm or cm/s), the MAVLink type, limits and what it changes.
Airframe (SIM_*) and controller-gain (SMC_*) entries are the fields of quadlink.core.params.Airframe / Gains; setting
one rebuilds the model coefficients or the SMC controller (validated by quadlink.core.params; rejected if invalid).
PARAM_SET of a read-only or invalid value is answered with PARAM_VALUE carrying the unchanged value (the
MAVLink parameter protocol's way of refusing, ML-DOC parameter.md) plus a STATUSTEXT with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from quadlink.link import mavlink as ml
from quadlink.core.params import Airframe, Gains

from sim_vehicle.inner import airframe_values as inner_airframe_values
from sim_vehicle.inner import param_rows as inner_param_rows

REAL = ml.MAV_PARAM_TYPE_REAL32
INT = ml.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamDef:
    key: str
    px4: str | None
    ap: str | None
    kind: int            # REAL or INT
    default: float
    lo: float
    hi: float
    unit: str
    doc: str
    ap_scale: float = 1.0     # shown value = SI value * ap_scale on ArduPilot (cm, cm/s)
    readonly: bool = False
    group: str = "vehicle"    # vehicle | airframe | gains


def _d(key, px4, ap, kind, default, lo, hi, unit, doc, **kw):
    return ParamDef(key, px4, ap, kind, default, lo, hi, unit, doc, **kw)


VEHICLE_PARAMS = [
    _d("of_loss_t", "COM_OF_LOSS_T", None, REAL, 1.0, 0.0, 60.0, "s",
       "offboard setpoint-stream loss timeout; then COM_OBL_RC_ACT (PX4-PARAMS)"),
    _d("obl_act", "COM_OBL_RC_ACT", None, INT, 0, 0, 7, "",
       "offboard-loss action: 0 position,1 altitude,2 stabilized,5 hold (all: HOLD), 3 return, 4 land, 6/7 disarm"),
    _d("disarm_prflt", "COM_DISARM_PRFLT", "DISARM_DELAY", REAL, 10.0, 0.0, 127.0, "s",
       "auto-disarm when armed on the ground without taking off (0 = never)"),
    _d("disarm_land", "COM_DISARM_LAND", None, REAL, 2.0, 0.0, 20.0, "s", "disarm this long after touchdown"),
    _d("takeoff_alt", "MIS_TAKEOFF_ALT", None, REAL, 2.5, 0.5, 100.0, "m",
       "takeoff altitude when MAV_CMD_NAV_TAKEOFF gives none (NaN param7)"),
    _d("rtl_alt", "RTL_RETURN_ALT", "RTL_ALT", REAL, 15.0, 1.0, 300.0, "m",
       "return altitude above home (RTL climbs to it if lower)", ap_scale=100.0),
    _d("land_speed", "MPC_LAND_SPEED", "LAND_SPEED", REAL, 0.7, 0.2, 5.0, "m/s",
       "descent speed in LAND / final RTL", ap_scale=100.0),
    _d("guid_timeout", None, "GUID_TIMEOUT", REAL, 3.0, 0.1, 5.0, "s",
       "GUIDED attitude/rate/actuator target timeout: then level and hold altitude (AP-PARAMS)"),
    _d("guid_options", None, "GUID_OPTIONS", INT, 0, 0, 255, "",
       "bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust, else climb rate (AP-PARAMS)"),
    _d("speed_up", None, "WPNAV_SPEED_UP", REAL, 2.5, 0.1, 10.0, "m/s",
       "climb rate at thrust 1.0 in climb-rate mode", ap_scale=100.0),
    _d("speed_dn", None, "WPNAV_SPEED_DN", REAL, 1.5, 0.1, 5.0, "m/s",
       "descent rate at thrust 0.0 in climb-rate mode", ap_scale=100.0),
    _d("thr_hover", "MPC_THR_HOVER", "MOT_THST_HOVER", REAL, 0.5, 0.0, 1.0, "",
       "hover throttle = weight / thrust_max of the airframe (read-only: change SIM_MASS or SIM_WMAX)",
       readonly=True),
    _d("sysid", "MAV_SYS_ID", "SYSID_THISMAV", INT, 1, 1, 254, "", "this vehicle's MAVLink system id"),
    _d("wind_n", "SIM_WIND_N", "SIM_WIND_N", REAL, 0.0, -50.0, 50.0, "m/s", "mean wind towards north"),
    _d("wind_e", "SIM_WIND_E", "SIM_WIND_E", REAL, 0.0, -50.0, 50.0, "m/s", "mean wind towards east"),
    _d("wind_d", "SIM_WIND_D", "SIM_WIND_D", REAL, 0.0, -20.0, 20.0, "m/s", "mean wind downwards"),
    _d("gust", "SIM_GUST", "SIM_GUST", REAL, 0.0, 0.0, 20.0, "m/s", "gust standard deviation per axis"),
    _d("noise", "SIM_NOISE", "SIM_NOISE", REAL, 0.0, 0.0, 10.0, "", "sensor noise scale (0 = off)"),
    _d("batt_mah", "SIM_BATT_MAH", "SIM_BATT_MAH", REAL, 8000.0, 100.0, 1e6, "mAh", "battery capacity"),
]

_AF_NAMES = {"mass_kg": "SIM_MASS", "arm_length_m": "SIM_ARM", "ixx_kg_m2": "SIM_IXX", "iyy_kg_m2": "SIM_IYY",
             "izz_kg_m2": "SIM_IZZ", "rotor_inertia_kg_m2": "SIM_JR", "thrust_coeff_N_s2": "SIM_KT",
             "drag_coeff_N_m_s2": "SIM_KD", "gravity_m_s2": "SIM_GRAV", "omega_max_rad_s": "SIM_WMAX",
             "motor_tau_s": "SIM_MOT_TAU", "linear_drag_N_s_m": "SIM_DRAG"}
_GAIN_NAMES = {"alpha_roll_1_s": "SMC_ALPHA_ROLL", "alpha_pitch_1_s": "SMC_ALPHA_PITCH",
               "alpha_yaw_1_s": "SMC_ALPHA_YAW", "k_switch_roll_rad_s2": "SMC_KSW_ROLL",
               "k_linear_roll_1_s": "SMC_KLIN_ROLL", "k_switch_pitch_rad_s2": "SMC_KSW_PITCH",
               "k_linear_pitch_1_s": "SMC_KLIN_PITCH", "k_switch_yaw_rad_s2": "SMC_KSW_YAW",
               "k_linear_yaw_1_s": "SMC_KLIN_YAW", "alpha_z_1_s": "SMC_ALPHA_Z", "k_switch_z_m_s2": "SMC_KSW_Z",
               "k_linear_z_1_s": "SMC_KLIN_Z", "alpha_xy_1_s": "SMC_ALPHA_XY", "k_switch_xy_m_s2": "SMC_KSW_XY",
               "k_linear_xy_1_s": "SMC_KLIN_XY", "tilt_max_deg": "SMC_TILT_MAX", "speed_max_xy_m_s": "SMC_VXY_MAX",
               "accel_max_xy_m_s2": "SMC_AXY_MAX", "speed_max_z_m_s": "SMC_VZ_MAX",
               "accel_max_z_m_s2": "SMC_AZ_MAX", "attitude_filter_wn_rad_s": "SMC_ATT_WN",
               "attitude_filter_zeta": "SMC_ATT_ZETA", "boundary_layer": "SMC_BLAYER", "function": "SMC_SWITCH"}
SWITCH_FUNCS = ("sign", "sat", "tanh")


def _model_defs(cls, names, group):
    out = []
    for f in fields(cls):
        if f.name not in names:
            continue
        n = names[f.name]
        if f.name == "function":
            out.append(_d("gains.function", n, n, INT, 0, 0, 2, "", "switching function 0 sign, 1 sat, 2 tanh",
                          group=group))
            continue
        if f.name == "name":
            continue
        out.append(_d(f"{group}.{f.name}", n, n, REAL, 0.0, -math.inf, math.inf, f.name.rsplit("_", 1)[-1],
                      f"{cls.__name__}.{f.name} (validated by quadlink.core.params)", group=group))
    return out


# the autopilots' inner-loop gains (sim_vehicle.inner.params: their names, shipped defaults, ranges, own units)
INNER_PARAMS = [_d("inner." + k, px4, ap, INT if integer else REAL, default, lo, hi, unit, doc, group="inner")
                for k, px4, ap, integer, default, lo, hi, unit, doc in inner_param_rows(None)]
# a plant with its own inner loop (RotorPy, sim_vehicle/physics_rotorpy.py) reports *its* low-level gains instead of
# the autopilots' (it does not run them): read-only, set with --rotorpy-param; quadlink's inner-loop model reads them
ROTORPY_PARAMS = [
    _d("rotorpy.kp_att", "RPY_KP_ATT", "RPY_KP_ATT", REAL, 0.0, 0.0, math.inf, "1/s^2",
       "RotorPy attitude P (cmd_ctatt: angular accel = -kp_att e_R - kd_att w)", readonly=True, group="rotorpy"),
    _d("rotorpy.kd_att", "RPY_KD_ATT", "RPY_KD_ATT", REAL, 0.0, 0.0, math.inf, "1/s",
       "RotorPy attitude D (cmd_ctatt)", readonly=True, group="rotorpy"),
    _d("rotorpy.k_w", "RPY_K_W", "RPY_K_W", REAL, 0.0, 0.0, math.inf, "1/s",
       "RotorPy body-rate P (cmd_ctbr: angular accel = -k_w (w - w_cmd))", readonly=True, group="rotorpy"),
]
ALL_PARAMS = (VEHICLE_PARAMS + INNER_PARAMS + ROTORPY_PARAMS + _model_defs(Airframe, _AF_NAMES, "airframe")
              + _model_defs(Gains, _GAIN_NAMES, "gains"))
assert all(len(n) <= 16 for p in ALL_PARAMS for n in (p.px4, p.ap) if n), "MAVLink param ids are at most 16 chars"


class ParamError(ValueError):
    pass


class ParamTypeError(ParamError):
    """PARAM_SET whose param_type is not the parameter's own (PX4 refuses it: mavlink_parameters.cpp accepts only
    (INT32, INT32) and (FLOAT, REAL32) and reports "[pm] param types mismatch")."""


class ParamTable:
    """Values (SI) by key, plus the personality's view: names, order, encodings."""

    def __init__(self, personality, airframe: Airframe, gains: Gains, on_change=None):
        self.pers = personality
        self.values = {p.key: float(p.default) for p in VEHICLE_PARAMS + INNER_PARAMS}
        for k, v in inner_airframe_values(airframe.name).items():     # the integrator's per-airframe values
            self.values["inner." + k] = float(v)
        self.hover_model = None             # callable(table) -> hover throttle of the inner loop, or None (linear)
        self.airframe, self.gains = airframe, gains
        self.on_change = on_change          # callable(key, table) after a successful set; may raise ValueError
        self._attr = personality.param_column
        self._show(("rotorpy",))            # personality.param_name: None = not shown there
        self._refresh_derived()

    def _show(self, hidden_groups) -> None:
        name = self.pers.param_name
        self.defs = sorted((p for p in ALL_PARAMS if name(p) and p.group not in hidden_groups), key=name)
        self.by_name = {name(p): p for p in self.defs}
        self.index = {name(p): i for i, p in enumerate(self.defs)}

    def use_own_inner_loop(self, gains: dict) -> None:
        """The plant runs its own attitude/rate controllers (RotorPy): show their gains (`gains`: kp_att, kd_att,
        k_w) and not the autopilots' inner-loop parameters, which it does not use."""
        for k, v in gains.items():
            self.values["rotorpy." + k] = float(v)
        self._show(("inner",))

    def __getitem__(self, key):
        return self.values[key]

    def name(self, p: ParamDef) -> str:
        return self.pers.param_name(p)

    def _scale(self, p: ParamDef) -> float:
        return p.ap_scale if self._attr == "ap" else 1.0

    def _refresh_derived(self):
        hm = self.hover_model
        self.values["thr_hover"] = hm(self) if hm is not None else self.airframe.hover_throttle

    def set_hover_model(self, fn) -> None:
        """fn(table) -> MPC_THR_HOVER / MOT_THST_HOVER through the attached inner loop's thrust chain."""
        self.hover_model = fn
        self._refresh_derived()

    def inner_getter(self):
        """g(key) -> inner-loop parameter value (sim_vehicle.inner.params key, the autopilot's own units)."""
        v = self.values
        return lambda k: v["inner." + k]

    def si_value(self, p: ParamDef) -> float:
        if p.group == "airframe":
            return float(getattr(self.airframe, p.key.split(".", 1)[1]))
        if p.group == "gains":
            f = p.key.split(".", 1)[1]
            v = getattr(self.gains, f)
            return float(SWITCH_FUNCS.index(v)) if f == "function" else float(v)
        return self.values[p.key]

    def wire(self, p: ParamDef):
        """(param_value float as sent, param_type) for PARAM_VALUE."""
        v = self.si_value(p) * self._scale(p)
        if p.kind == INT:
            return self.pers.encode_int(int(round(v))), INT
        return float(v), REAL

    def set_from_wire(self, name: str, value: float, ptype: int) -> ParamDef:
        """Apply PARAM_SET; raise ParamError(reason) if refused (the caller echoes the old value)."""
        p = self.by_name.get(name)
        if p is None:
            raise ParamError(f"unknown parameter {name!r}")
        if p.readonly:
            raise ParamError(f"{name} is read-only")
        if self.pers.param_bytewise and ptype != p.kind:
            # PX4 decodes INT32 bytewise: a REAL32 6.6 would otherwise become 7, an INT32 5 bit pattern a
            # denormal float. ArduPilot ignores param_type (C-cast floats either way), so it keeps converting.
            raise ParamTypeError(f"{name}: param type {ptype} does not match its type "
                                 f"{'INT32' if p.kind == INT else 'REAL32'} ({p.kind})")
        floats = ptype in (ml.MAV_PARAM_TYPE_REAL32, ml.MAV_PARAM_TYPE_REAL64)
        if not math.isfinite(value) and (floats or not self.pers.param_bytewise):
            # before decoding (a bytewise INT32's bits may spell a NaN; a C-cast one may not): an integer type's
            # NaN made decode_int raise ValueError in the handler (ArduPilot, which ignores param_type);
            # ArduPilot's GCS_Param refuses a NaN/inf PARAM_SET too
            raise ParamError(f"{name}: value must be finite")
        if ptype in (ml.MAV_PARAM_TYPE_REAL32, ml.MAV_PARAM_TYPE_REAL64):
            raw = float(value)
        else:
            raw = float(self.pers.decode_int(value))
        if not math.isfinite(raw):
            raise ParamError(f"{name}: value must be finite")
        si = raw / self._scale(p)
        if p.kind == INT:
            if self.pers.param_bytewise:
                si = float(int(round(si)))      # PX4: the INT32's own bits, already whole
            else:
                # ArduPilot (AP_Param::set_float): the float it got, plus 0.01 away from zero, cast to the integer
                # type, which truncates: 8.6 -> 8, -0.6 -> 0 (round() gave 9 and -1)
                f = float(value) / self._scale(p)
                si = float(math.trunc(f + math.copysign(0.01, f)))
        else:                       # a REAL32 on the wire: a bound itself (e.g. 0.6 -> 0.6000000238) is in range
            tol = 1e-6 * max(1.0, abs(p.lo), abs(p.hi))
            si = p.lo if p.lo - tol <= si < p.lo else p.hi if p.hi < si <= p.hi + tol else si
        if not p.lo <= si <= p.hi:
            # stricter than both autopilots, on purpose (docs/sim_vehicle.md, "Parameters"): PX4's PARAM_SET checks
            # only the type and ArduPilot's only NaN/inf -- the ranges are ground-station metadata -- but this
            # vehicle's models are written and checked inside them, and ArduPilot guards many values elsewhere
            # (pre-arm checks, constrain at use) that the simulation does not model
            raise ParamError(f"{name}: {raw:g} out of range [{p.lo * self._scale(p):g}, {p.hi * self._scale(p):g}]")
        self._apply(p, si)
        return p

    def set_si(self, key: str, si: float) -> None:
        p = next(d for d in ALL_PARAMS if d.key == key)
        self._apply(p, si)

    def _apply(self, p: ParamDef, si: float) -> None:
        old_af, old_g, old_v = self.airframe, self.gains, dict(self.values)
        try:
            if p.group == "airframe":
                self.airframe = _replace(self.airframe, p.key.split(".", 1)[1], si)
            elif p.group == "gains":
                f = p.key.split(".", 1)[1]
                val = SWITCH_FUNCS[int(si)] if f == "function" else si
                self.gains = _replace(self.gains, f, val)
            else:
                self.values[p.key] = si
            self._refresh_derived()
            if self.on_change:
                self.on_change(p.key, self)
        except (ValueError, IndexError) as e:
            self.airframe, self.gains, self.values = old_af, old_g, old_v
            raise ParamError(f"{self.name(p)}: {e}") from None


def _replace(obj, field_name, value):
    import dataclasses
    try:
        return dataclasses.replace(obj, **{field_name: value})
    except ValueError as e:
        raise ValueError(str(e).split(": ")[-1]) from None
