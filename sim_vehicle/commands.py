"""COMMAND_LONG / COMMAND_INT (one handler per MAV_CMD) and the SET_MODE message.

Every command addressed to us gets exactly one COMMAND_ACK, sent from (sysid, 1) with target fields = the
requester (reference §4.2, ML-DOC command.md). Retries (MAVSDK re-sends with confirmation+1 after 0.5 s) are
idempotent: the handlers look at the vehicle state, so asking to arm an armed vehicle, or to enter the mode it
is in, is ACCEPTED again. Unused params may be NaN (MAVSDK sends them so): handlers only read what they use.
Unknown commands -> MAV_RESULT_UNSUPPORTED. Commands for another system, or for a component other than 0/1,
are not acted on and not acknowledged (counted, logged); commands carrying our own sysid+compid as sender are
ignored (PX4-RX: loops).
"""
from __future__ import annotations

import math

from quadlink.autopilots import CommandRefused
from quadlink.core.frames import ned_from_paper, paper_from_ned, yaw_paper_from_ned
from quadlink.link import mavlink as ml

ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = (ml.MAV_RESULT_ACCEPTED, ml.MAV_RESULT_TEMPORARILY_REJECTED,
                                                       ml.MAV_RESULT_DENIED, ml.MAV_RESULT_UNSUPPORTED,
                                                       ml.MAV_RESULT_FAILED)
FORCE_MAGIC = 21196
REQUESTABLE = {ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION"}


class Commands:
    def __init__(self, vehicle):
        self.v = vehicle
        C = ml
        self.handlers = {
            C.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            C.MAV_CMD_DO_SET_MODE: self.do_set_mode,
            C.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            C.MAV_CMD_NAV_LAND: self.land,
            C.MAV_CMD_NAV_RETURN_TO_LAUNCH: self.rtl,
            C.MAV_CMD_NAV_LOITER_UNLIM: self.loiter,
            C.MAV_CMD_DO_REPOSITION: self.reposition,
            C.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            C.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            C.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.request_capabilities,
            C.MAV_CMD_GET_HOME_POSITION: self.get_home_position,
        }

    # ------------------------------------------------------------------ dispatch
    def handle(self, link, m, is_int: bool) -> None:
        v = self.v
        if not v.addressed_to_me(m, "command"):
            return
        if is_int:
            p = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        else:
            p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        h = self.handlers.get(m.command)
        after = None
        if h is None:
            result, reason = UNSUPPORTED, f"command {m.command} not supported"
        else:
            try:
                r = h(link, p, m)
            except Exception as e:          # a handler bug must not take the vehicle down
                v.log(f"command {m.command} handler error: {type(e).__name__}: {e}")
                r = (FAILED, "internal error")
            result, reason = r[0], r[1]
            after = r[2] if len(r) > 2 else None
        if result not in (ACCEPTED,):
            v.log(f"COMMAND {m.command} from {m.get_srcSystem()}/{m.get_srcComponent()}: result {result} ({reason})",
                  key=f"cmd:{result}:{reason[:12]}")
        link.send(ml.MAVLink_command_ack_message(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
        if after is not None:
            after()

    # ------------------------------------------------------------------ commands
    def arm_disarm(self, link, p, m):
        v, fc = self.v, self.v.fc
        force = _near(p[1], FORCE_MAGIC)
        if p[0] == 1.0:
            if fc.armed:
                return ACCEPTED, "already armed"
            if not v.physics.landed and not force:
                return DENIED, "not landed"
            if not force:
                ok, why = self._arm_checks()
                if not ok:
                    v.statustext(4, f"Arming denied: {why}", refusal=True)
                    return DENIED, why
            fc.arm(v.t_us)
            return ACCEPTED, ""
        if p[0] == 0.0:
            if not fc.armed:
                return ACCEPTED, "already disarmed"
            if not v.physics.landed and not force:
                v.statustext(4, "Disarming denied: not landed", refusal=True)
                return DENIED, "in air"
            fc.disarm("commanded" + (" (forced)" if force else ""))
            return ACCEPTED, ""
        return DENIED, f"param1 must be 0 or 1, got {p[0]!r}"

    def _arm_checks(self):
        v, fc = self.v, self.v.fc
        if not v.prearm_ok():
            return False, "pre-arm checks failed"
        pers = v.pers                          # the autopilot's arming rules (quadlink.autopilots)
        if fc.mode in pers.arm_mode_switch:
            fc.set_mode(pers.arm_mode_switch[fc.mode], "arming")
        if pers.armable_modes is not None and fc.mode not in pers.armable_modes:
            return False, "Mode not armable"
        if fc.mode in pers.stream_modes and not fc.offboard_stream_ok(v.t_us):
            return False, "no offboard setpoints"
        return True, ""

    def _set_mode(self, mode, src=None):
        v, fc = self.v, self.v.fc
        if mode is None:
            return DENIED, "unknown or unsupported mode"
        if mode == fc.mode:
            return ACCEPTED, "already in mode"
        if mode in v.pers.stream_modes and not fc.offboard_stream_ok(v.t_us):
            v.statustext(4, "Switching to Offboard denied: no setpoint stream", refusal=True)
            return TEMP_REJECTED, "no offboard setpoint stream"
        if mode in v.pers.stream_modes and src is not None and src != fc.controller_id and src != v.cfg.controller:
            # takeover rule: whoever asks for OFFBOARD must be the one streaming (docs/reliability.md)
            v.statustext(4, "Switching to Offboard denied: setpoints come from another sender", refusal=True)
            return TEMP_REJECTED, f"setpoints are streamed by {fc.controller_id}, not by the requester"
        if mode == "TAKEOFF":
            if not fc.armed:
                return DENIED, "takeoff needs an armed vehicle"
            fc.takeoff_alt = v.params["takeoff_alt"]
        fc.set_mode(mode, "commanded")
        return ACCEPTED, ""

    def do_set_mode(self, link, p, m):
        if not all(math.isfinite(x) for x in (p[0], p[1])):
            return DENIED, "mode params not finite"
        sub = p[2] if math.isfinite(p[2]) else 0.0
        return self._set_mode(self.v.pers.decode_mode(int(p[0]), p[1], sub), (m.get_srcSystem(), m.get_srcComponent()))

    def takeoff(self, link, p, m):
        v, fc = self.v, self.v.fc
        if not fc.armed:
            return DENIED, "not armed"
        try:
            alt = v.pers.takeoff_alt_m(fc.mode, p[6], v.home[2], v.params["takeoff_alt"])
        except CommandRefused as e:
            return e.result, str(e)
        mode_after = "TAKEOFF"
        if alt > 500:
            return DENIED, "takeoff altitude above 500 m"
        if fc.mode == "TAKEOFF" and abs(fc.takeoff_alt - alt) < 1e-3:
            return ACCEPTED, "already taking off"
        fc.takeoff_alt = alt
        if fc.mode == "TAKEOFF":
            fc._active = None
        else:
            fc.set_mode(mode_after, "takeoff")
        v.statustext(6, f"Takeoff to {alt:.1f} m")
        return ACCEPTED, ""

    def land(self, link, p, m):
        return self._set_mode("LAND")

    def rtl(self, link, p, m):
        return self._set_mode("RTL")

    def loiter(self, link, p, m):
        return self._set_mode("HOLD")

    def reposition(self, link, p, m):
        """MAV_CMD_DO_REPOSITION (MAVSDK goto_location, QGC 'go to'): fly to lat/lon/alt and hold there.
        PX4 -> AUTO.LOITER at the point; ArduPilot -> a GUIDED position target. NaN keeps that coordinate.
        COMMAND_INT: frame GLOBAL(_INT) = altitude AMSL, GLOBAL_RELATIVE_ALT(_INT) = above home; COMMAND_LONG:
        param5/6 degrees, param7 AMSL."""
        v, fc = self.v, self.v.fc
        if not fc.armed or v.physics.landed:
            return DENIED, "reposition needs an armed vehicle in the air"
        x = v.physics.x
        lat0, lon0, alt0 = v.home
        is_int = m.get_type() == "COMMAND_INT"
        frame = m.frame if is_int else ml.MAV_FRAME_GLOBAL
        if frame not in (ml.MAV_FRAME_GLOBAL, ml.MAV_FRAME_GLOBAL_INT, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                         ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return DENIED, f"frame {frame} not supported"
        lat = p[4] / 1e7 if is_int else p[4]
        lon = p[5] / 1e7 if is_int else p[5]
        if is_int and (m.x == 0 and m.y == 0):          # INT32 'unset' convention
            lat = lon = math.nan
        if (math.isfinite(lat) and abs(lat - lat0) > 0.5) or (math.isfinite(lon) and abs(lon - lon0) > 0.5):
            return DENIED, "target too far from home"
        r = 6_378_137.0
        n = math.radians(lat - lat0) * r if math.isfinite(lat) else x[8]
        e = math.radians(lon - lon0) * r * math.cos(math.radians(lat0)) if math.isfinite(lon) else \
            ned_from_paper((x[8], x[10], x[6]))[1]
        rel = p[6] if frame in (ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) else \
            p[6] - alt0
        up = rel if math.isfinite(rel) else x[6]
        if not 0.0 <= up <= 500.0:
            return DENIED, "altitude outside 0..500 m above home"
        yaw = yaw_paper_from_ned(math.radians(p[3])) if math.isfinite(p[3]) else None   # NED yaw deg -> psi
        target = paper_from_ned((n, e, 0.0))[:2] + (up,)                  # NED -> paper (quadlink.core.frames)
        hold = v.pers.reposition_hold_mode     # hold at the point in this mode, or take it as a position target
        if hold is not None:
            fc.reposition = (target, yaw)
            if fc.mode != hold:
                fc.set_mode(hold, "reposition")
            fc._active = None
        else:
            if fc.mode not in v.pers.reposition_modes:
                return DENIED, f"reposition only in {v.pers.mode_label(v.pers.reposition_modes[0])}"
            from sim_vehicle.setpoints import Setpoint
            sp = Setpoint("position", source=(m.get_srcSystem(), m.get_srcComponent()), pos=target, yaw=yaw)
            fc.accept_setpoint(sp, v.t_us)
            if fc.mode in v.pers.target_ends_mode:
                fc.set_mode(v.pers.target_ends_mode[fc.mode], "reposition")
        return ACCEPTED, ""

    def request_message(self, link, p, m):
        mid, why = _message_id(p[0])
        if why:
            return DENIED, why
        return self._send_once(link, mid)

    def _send_once(self, link, msg_id):
        v = self.v
        name = REQUESTABLE.get(msg_id) or v.stream_name(msg_id)
        if name is None:
            return DENIED, f"message {msg_id} cannot be requested"
        msg = v.telemetry.build(name)
        return ACCEPTED, "", (lambda: link.send(msg))

    def request_capabilities(self, link, p, m):
        return self._send_once(link, ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def get_home_position(self, link, p, m):
        return self._send_once(link, ml.MAVLINK_MSG_ID_HOME_POSITION)

    def set_message_interval(self, link, p, m):
        v = self.v
        mid, why = _message_id(p[0])
        if why:
            return DENIED, why
        if not math.isfinite(p[1]):
            return DENIED, "interval not finite"
        name = v.stream_name(mid)
        if name is None:
            return DENIED, f"message {mid} cannot be streamed"
        iv = int(p[1])
        if iv < -1 or iv > MAX_INTERVAL_US:
            return DENIED, f"interval must be -1, 0 or 1..{MAX_INTERVAL_US} us"
        if 0 < iv < 1000:
            iv = 1000              # at most 1 kHz (the physics rate)
        v.streams_for(link).set_interval(name, iv, v.t_us)
        return ACCEPTED, ""

    def get_message_interval(self, link, p, m):
        v = self.v
        mid, why = _message_id(p[0])
        if why:
            return DENIED, why
        name = v.stream_name(mid)
        iv = v.streams_for(link).get_interval(name) if name else 0
        return ACCEPTED, "", (lambda: link.send(ml.MAVLink_message_interval_message(mid, iv)))

    # ------------------------------------------------------------------ SET_MODE message
    def handle_set_mode(self, link, m) -> None:
        v = self.v
        if m.target_system not in (0, v.sysid):            # 0 = broadcast (MAVLink addressing rules)
            v.count_ignored("SET_MODE for another system")
            return
        if m.get_srcSystem() == v.sysid and m.get_srcComponent() == 1:
            v.count_ignored("SET_MODE from our own system/component id")
            return
        result, reason = self._set_mode(v.pers.decode_set_mode(m.base_mode, m.custom_mode),
                                        (m.get_srcSystem(), m.get_srcComponent()))
        if result != ACCEPTED:
            v.log(f"SET_MODE {m.custom_mode}: result {result} ({reason})")
        # ArduPilot acknowledges SET_MODE with COMMAND_ACK(command = 11) (AP-GCS); harmless for PX4 clients
        link.send(ml.MAVLink_command_ack_message(ml.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, m.get_srcSystem(),
                                                 m.get_srcComponent()))


MAX_MESSAGE_ID = 65535           # MESSAGE_INTERVAL.message_id is a uint16
MAX_INTERVAL_US = 2**31 - 1      # MESSAGE_INTERVAL.interval_us is an int32


def _message_id(x):
    """(id, None) for a float command parameter naming a message this dialect knows, else (None, reason)."""
    if not math.isfinite(x) or x != int(x):
        return None, f"message id {x!r} is not an integer"
    mid = int(x)
    if not 0 <= mid <= MAX_MESSAGE_ID:
        return None, f"message id {mid} outside 0..{MAX_MESSAGE_ID}"
    if mid not in ml.mavlink_map:
        return None, f"message id {mid} unknown"
    return mid, None


def _near(v, target):
    return math.isfinite(v) and abs(v - target) < 0.5
