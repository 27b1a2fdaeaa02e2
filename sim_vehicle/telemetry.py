"""Telemetry: one builder per message (state -> MAVLink, through quadlink.core.frames), and per-link streams.

All timestamps are simulated time. Which message goes out when is sim_vehicle.streams (each personality's default
rates per link, SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM); the state they report is the estimate of
sim_vehicle.estimator (the true state, or delayed and noisy with --latency-ms / --noise).
"""
from __future__ import annotations

import math
import struct

from quadlink.autopilots import SIM_PRODUCT_ID, SIM_VENDOR_ID
from quadlink.core.frames import euler_to_quat, flip_euler, flip_vec, up_from_down
from quadlink.link import mavlink as ml
from quadlink.core.model import P, PHI, PSI, Q, R, THETA, VX, VY, VZ, X, Y, Z

from quadlink.link.codecs import CODEC_BY_CLASS

from sim_vehicle.estimator import Estimator
from sim_vehicle.streams import AP_STREAMS, STREAMABLE, Streams  # noqa: F401  (re-exported)

EARTH_R_M = 6_378_137.0
DEFAULT_HZ = {n: 1.0 for n in STREAMABLE}     # the message names this module builds (rates: sim_vehicle.streams)
SENSORS = (ml.MAV_SYS_STATUS_SENSOR_3D_GYRO | ml.MAV_SYS_STATUS_SENSOR_3D_ACCEL | ml.MAV_SYS_STATUS_SENSOR_3D_MAG
           | ml.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | ml.MAV_SYS_STATUS_SENSOR_GPS
           | ml.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | ml.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | ml.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | ml.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | ml.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | ml.MAV_SYS_STATUS_AHRS | ml.MAV_SYS_STATUS_SENSOR_BATTERY)
NAN = float("nan")
# the lockstep frame (sim_vehicle.lockstep), in the order it is sent; LOCAL_POSITION_NED last = end of frame
FRAME = ("ATTITUDE", "ACTUATOR_OUTPUT_STATUS", "LOCAL_POSITION_NED")
_ATT = CODEC_BY_CLASS[ml.MAVLink_attitude_message]
_AOS = CODEC_BY_CLASS[ml.MAVLink_actuator_output_status_message]
_LPN = CODEC_BY_CLASS[ml.MAVLink_local_position_ned_message]
_ATT_PACK, _LPN_PACK = _ATT._struct.pack, _LPN._struct.pack
_AOS4_PACK = struct.Struct(_AOS._struct.format.replace("32f", "4f")).pack   # its first 4 actuators only


class Telemetry:
    """Builds messages from the vehicle's state. `build(name)` -> message object or None; `fields(name)` ->
    (message class, its constructor's arguments) or None, which MavConnection.send_args packs without building
    the object (the per-step frame: quadlink.link.codecs, the same bytes)."""

    def __init__(self, vehicle):
        self.v = vehicle
        names = (*DEFAULT_HZ, "AUTOPILOT_VERSION")
        # name -> (class, builder returning the class's constructor arguments)
        self.builders = {n: (getattr(ml, f"MAVLink_{n.lower()}_message"), getattr(self, "_" + n.lower()))
                         for n in names}
        cfg = vehicle.cfg
        self.est = Estimator(vehicle.physics, getattr(cfg, "latency_ms", 0.0), getattr(cfg, "noise_sigmas", ()))

    def build(self, name: str):
        b = self.builders.get(name)
        return b[0](*b[1]()) if b else None

    def fields(self, name: str):
        b = self.builders.get(name)
        return (b[0], b[1]()) if b else None

    def frame_payloads(self):
        """FRAME as (codec, payload) pairs for MavConnection.send_payloads, built and packed in one call: the
        fields of _attitude(), _actuator_output_status() (4 actuators: the 28 zeros after them are cut from a
        MAVLink 2 payload anyway) and _local_position_ned(), so the same packets as send_args of fields(name)
        for each (tests/test_vehicle.py). The per-step frame of every lockstep step."""
        v = self.v
        t = v.t_us
        if self._frames_t != t:
            self._frames()
        (ned, vel), (eul, rates) = self._frames_c
        ms = (t // 1000) & 0xFFFFFFFF
        w = v.physics.w
        aos = _AOS4_PACK(t, 4, *w) if len(w) == 4 else _AOS._struct.pack(t, 4, *w, *[0.0] * (32 - len(w)))
        return ((_ATT, _ATT_PACK(ms, *eul, *rates)), (_AOS, aos), (_LPN, _LPN_PACK(ms, *ned, *vel)))

    # -- helpers
    def _est(self):
        """(x, world acceleration) as the estimator reports them now (sim_vehicle.estimator)."""
        return self.est.state(self.v.t_us)

    _frames_t = None

    def _frames(self):
        """(position, velocity) NED and ((roll, pitch, yaw), body rates FRD) of the estimate now, converted once
        per vehicle time (the estimator's own cache has the same key), for all the messages built at it."""
        t = self.v.t_us
        if self._frames_t != t:
            x = self._est()[0]
            self._frames_c = ((flip_vec((x[X], x[Y], x[Z])), flip_vec((x[VX], x[VY], x[VZ]))),
                              (flip_euler(x[PHI], x[THETA], x[PSI]), flip_vec((x[P], x[Q], x[R]))))
            self._frames_t = t
        return self._frames_c

    def _ned(self):
        return self._frames()[0]

    def _euler(self):
        return self._frames()[1]

    def _ms(self):
        return (self.v.t_us // 1000) & 0xFFFFFFFF

    def _latlon(self):
        (n, e, d), _ = self._ned()
        lat0, lon0, alt0 = self.v.home
        lat = lat0 + math.degrees(n / EARTH_R_M)
        lon = lon0 + math.degrees(e / (EARTH_R_M * math.cos(math.radians(lat0))))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), alt0 - d

    # -- builders
    def _heartbeat(self):
        v, fc = self.v, self.v.fc
        return (
            ml.MAV_TYPE_QUADROTOR, v.pers.mav_autopilot, v.pers.base_mode(fc.mode, fc.armed),
            v.pers.custom_mode(fc.mode), v.pers.system_status(fc.armed, v.physics.landed, fc.failsafe), 3)

    def _attitude(self):
        (r, p, y), (pr, qr, rr) = self._euler()
        return (self._ms(), r, p, y, pr, qr, rr)

    def _attitude_quaternion(self):
        (r, p, y), (pr, qr, rr) = self._euler()
        q = euler_to_quat(r, p, y)
        return (self._ms(), q[0], q[1], q[2], q[3], pr, qr, rr, (0, 0, 0, 0))

    def _attitude_target(self):
        """What the inner loop tracks (PX4's vehicle_attitude_setpoint / vehicle_rates_setpoint): with an
        autopilot inner loop active its attitude target (or, for a rate setpoint, the attitude with bit 128 set),
        rate setpoint and thrust demand; otherwise the attitude and rates flown and the thrust produced."""
        ph = self.v.physics
        loop = getattr(ph, "inner", None)
        (r, p, y), rates = self._euler()
        q, mask = euler_to_quat(r, p, y), 0
        thrust = ph.thrust_N / ph.airframe.thrust_max_N
        if loop is not None and loop.active:
            kind, value = loop.target
            if kind == "attitude":
                q = value
            else:
                mask = ml.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
            rates, thrust = loop.ctl.last_rate_sp, loop.thrust
        return (self._ms(), mask, q, rates[0], rates[1], rates[2], thrust)

    def _local_position_ned(self):
        (n, e, d), (vn, ve, vd) = self._ned()
        return (self._ms(), n, e, d, vn, ve, vd)

    def _global_position_int(self):
        lat, lon, alt = self._latlon()
        (_, _, d), (vn, ve, vd) = self._ned()
        (_, _, yaw), _ = self._euler()
        hdg = int(round(math.degrees(yaw) * 100)) % 36000
        return (self._ms(), lat, lon, int(alt * 1000), int(up_from_down(d) * 1000),
                _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), hdg)

    def _odometry(self):
        (n, e, d), (vn, ve, vd) = self._ned()
        (r, p, y), (pr, qr, rr) = self._euler()
        q = euler_to_quat(r, p, y)
        # velocity in the child frame BODY_FRD: R^T v (R from q, body->NED)
        cy, sy, cp, sp_, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
        bx = cp * cy * vn + cp * sy * ve - sp_ * vd
        by = (sr * sp_ * cy - cr * sy) * vn + (sr * sp_ * sy + cr * cy) * ve + sr * cp * vd
        bz = (cr * sp_ * cy + sr * sy) * vn + (cr * sp_ * sy - sr * cy) * ve + cr * cp * vd
        cov = [NAN] + [0.0] * 20
        return (self.v.t_us, ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_BODY_FRD, n, e, d, q,
                bx, by, bz, pr, qr, rr, cov, cov, 0, ml.MAV_ESTIMATOR_TYPE_NAIVE, 100)

    def _highres_imu(self):
        ph = self.v.physics
        x, acc = self._est()
        f = flip_vec(ph.specific_force_body_flu(x, acc))
        _, (pr, qr, rr) = self._euler()
        alt = self.v.home[2] + x[Z]
        press = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return (
            self.v.t_us, ph.noisy(f[0], 0.05), ph.noisy(f[1], 0.05), ph.noisy(f[2], 0.05),
            pr, qr, rr, 0.21, 0.0, 0.42,
            ph.noisy(press, 0.01), 0.0, alt, 25.0, 0x1FFF, 0)

    def _sys_status(self):
        v = self.v
        health = SENSORS
        if v.prearm_ok():
            health |= ml.MAV_SYS_STATUS_PREARM_CHECK
        health |= v.pers.extra_sensor_health    # ArduPilot: the fence healthy (not breached) even when absent
        b = v.battery
        st = v.link_stats_total()
        return (
            SENSORS, SENSORS, health, int(v.load_permille), int(b.voltage_v * 1000), int(b.current_a * 100),
            int(b.remaining_pct), 0, min(st, 65535), min(v.rejected_setpoints, 65535),
            min(v.ignored_messages, 65535), 0, 0)

    def _extended_sys_state(self):
        return (ml.MAV_VTOL_STATE_UNDEFINED, self.v.landed_state())

    def _home_position(self):
        lat0, lon0, alt0 = self.v.home
        return (int(round(lat0 * 1e7)), int(round(lon0 * 1e7)), int(alt0 * 1000),
                0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, self.v.t_us)

    def _gps_raw_int(self):
        lat, lon, alt = self._latlon()
        _, (vn, ve, _vd) = self._ned()
        gs = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if gs > 0.2 else 65535
        return (self.v.t_us, ml.GPS_FIX_TYPE_3D_FIX, lat, lon, int(alt * 1000),
                80, 120, int(gs * 100), cog, 14)

    def _battery_status(self):
        b = self.v.battery
        cell = int(b.voltage_v * 1000 / 4)
        volts = [cell] * 4 + [65535] * 6
        return (0, ml.MAV_BATTERY_FUNCTION_ALL, ml.MAV_BATTERY_TYPE_LIPO, 2500,
                volts, int(b.current_a * 100), int(b.consumed_mah),
                int(b.consumed_mah * 3.6 * 14.8 / 100), int(b.remaining_pct))

    def _vfr_hud(self):
        (_, _, d), (vn, ve, vd) = self._ned()
        (_, _, yaw), _ = self._euler()
        ph = self.v.physics
        thr = int(round(100 * ph.thrust_N / ph.airframe.thrust_max_N))
        gs = math.hypot(vn, ve)
        return (gs, gs, int(round(math.degrees(yaw))) % 360, thr,
                self.v.home[2] + up_from_down(d), up_from_down(vd))

    def _servo_output_raw(self):
        ph = self.v.physics
        wm = ph.c.omega_max_rad_s
        pwm = [int(1000 + 1000 * w / wm) if self.v.fc.armed else 900 for w in ph.w]
        return (self.v.t_us & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0)

    def _actuator_output_status(self):
        w = self.v.physics.w
        return (self.v.t_us, 4, list(w) + [0.0] * 28)

    def _autopilot_version(self):
        v = self.v
        return (
            v.pers.caps, v.pers.flight_sw_version(), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, SIM_VENDOR_ID, SIM_PRODUCT_ID,
            0x5155414400000000 | v.sysid, [0] * 18)


def _i16(v):
    v = int(round(v))
    return -32768 if v < -32768 else 32767 if v > 32767 else v
