"""The autopilot profile seam (quadlink.autopilots): mode numbers round-trip against pymavlink's own tables,
every profile exposes the same attributes, and a third autopilot defined in one module (here written by the
test, registered only in the processes that import it) is detected, encoded, impersonated by sim_vehicle and
flown by `quadlink fly` without touching any other module."""
from __future__ import annotations

import importlib
import math
import sys

import pytest
from pymavlink import mavutil

from quadlink import autopilots, outputs
from quadlink.autopilots import ardupilot, px4
from quadlink.link import mavlink as ml
from quadlink.offboard import detect
from quadlink.offboard.safety import prearm_refusal
from quadlink.offboard.telemetry import Heartbeat

MAV = ml.MAVLink(None, 1, 1)
CUSTOM = ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _heartbeat_msg(autopilot, base_mode, custom_mode, status=ml.MAV_STATE_STANDBY):
    m = MAV.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, autopilot, base_mode, custom_mode, status)
    return MAV.decode(bytearray(m.pack(MAV)))


# ------------------------------------------------------------------------------ pymavlink's tables
def test_px4_modes_round_trip_against_pymavlink():
    p = autopilots.by_name("px4")
    for name, (base, main, sub) in mavutil.px4_map.items():
        cm = px4.custom(main, sub)
        assert mavutil.interpret_px4_mode(base, cm) == name
        # our names: pymavlink's PX4_CUSTOM_MAIN_MODE_* / PX4_CUSTOM_SUB_MODE_AUTO_* constants, AUTO.<sub>
        auto = main == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
        want = ("AUTO.%s" % px4.AUTO_SUB_NAMES[sub]) if auto else px4.MAIN_NAMES[main]
        assert p.mode_name(cm) == want and getattr(mavutil, "PX4_CUSTOM_MAIN_MODE_" + want.split(".")[0]) == main
        assert px4.custom(*p.set_mode_params(cm)) == cm          # DO_SET_MODE param2/param3 -> the same mode
        assert p.in_mode(cm, cm)
    # every behaviour sim_vehicle reports decodes back to itself, from DO_SET_MODE params and from SET_MODE
    for behaviour in px4.REPORTED_AS:
        cm = p.custom_mode(behaviour)
        assert p.decode_mode(CUSTOM, *p.set_mode_params(cm)) == behaviour
        assert p.decode_set_mode(CUSTOM, cm) == behaviour
        hb = _heartbeat_msg(p.mav_autopilot, p.base_mode(behaviour, False), cm)
        assert mavutil.mode_string_v10(hb) == px4.REPORTED_AS[behaviour]   # what MAVProxy shows
    assert p.mode_name(p.offboard_mode()) == "OFFBOARD" and p.mode_name(p.land_mode()) == "AUTO.LAND"
    assert p.mode_name(p.hold_mode()) == "AUTO.LOITER"
    assert p.decode_mode(0, 6, 0) is None                         # custom-mode flag clear: not a custom mode


def test_ardupilot_modes_round_trip_against_pymavlink():
    p = autopilots.by_name("ardupilot")
    for number, name in mavutil.mode_mapping_acm.items():
        assert p.mode_name(number) == name
        assert p.set_mode_params(number) == (number,) and p.in_mode(number, number)
    assert mavutil.mode_mapping_bynumber(ml.MAV_TYPE_QUADROTOR) == mavutil.mode_mapping_acm
    for behaviour, name in ardupilot.REPORTED_AS.items():
        cm = p.custom_mode(behaviour)
        assert mavutil.mode_mapping_acm[cm] == name
        back = p.decode_mode(CUSTOM, *p.set_mode_params(cm), 0)
        assert back == ("GUIDED" if behaviour == "TAKEOFF" else behaviour)       # takeoff runs inside GUIDED
        assert p.decode_set_mode(CUSTOM, cm) == back
        hb = _heartbeat_msg(p.mav_autopilot, p.base_mode(behaviour, True), cm)
        assert mavutil.mode_string_v10(hb) == name
    assert (p.mode_name(p.offboard_mode(True)), p.mode_name(p.offboard_mode(False))) == ("GUIDED", "GUIDED_NOGPS")
    assert p.mode_name(p.land_mode()) == "LAND" and p.mode_name(p.hold_mode()) == "LOITER"
    assert p.decode_mode(CUSTOM, 3, 0) is None                    # AUTO: a real mode sim_vehicle does not fly


def test_parameter_encodings_bytewise_and_c_cast():
    p, a = autopilots.by_name("px4"), autopilots.by_name("ardupilot")
    for v in (0, 1, 8, 255, -3, 2**31 - 1):
        assert p.decode_int(p.encode_int(v)) == v and a.decode_int(a.encode_int(v)) == v
    assert a.encode_int(8) == 8.0 and p.encode_int(8) != 8.0 and p.encode_int(8) < 1e-40    # a denormal
    assert (p.hover_thrust_param, a.hover_thrust_param) == ("MPC_THR_HOVER", "MOT_THST_HOVER")
    assert (p.offboard_loss_param, a.offboard_loss_param) == ("COM_OF_LOSS_T", "GUID_TIMEOUT")
    # the capability bits the bundled vehicle advertises say which encoding it uses
    assert p.caps & ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE and not a.caps & \
        ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert a.caps & ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


def test_thrust_rules_and_default_homes():
    a = autopilots.by_name("ardupilot")
    assert "bit 3" in a.thrust_refusal({"GUID_OPTIONS": 0}.get) and "cannot read" in a.thrust_refusal({}.get)
    assert a.thrust_refusal({"GUID_OPTIONS": 8}.get) is None and a.thrust_refusal({"GUID_OPTIONS": 9}.get) is None
    assert autopilots.by_name("px4").thrust_refusal({}.get) is None      # PX4 never reads a parameter for it
    for reason in (a.thrust_refusal({"GUID_OPTIONS": 0}.get), a.thrust_refusal({}.get)):
        assert "\n" not in reason
    # SITL default homes: PX4 Zurich, ArduPilot CMAC (Canberra)
    assert autopilots.by_name("px4").home == (47.397742, 8.545594, 488.0)
    assert autopilots.by_name("ardupilot").home == (-35.363261, 149.165230, 584.0)


# ------------------------------------------------------------------------------ one shape for all
def _own(profile, attr):
    return any(attr in vars(k) for k in type(profile).__mro__ if k not in (autopilots.AutopilotProfile, object))


def test_every_profile_exposes_the_same_attributes():
    ps = autopilots.profiles()
    assert {p.name for p in ps} >= {"px4", "ardupilot"}
    nullable = {"armable_modes", "setpoint_modes", "actuator_max_version", "reposition_hold_mode"}
    for attr in autopilots.PROFILE_ATTRIBUTES:
        kinds = set()
        for p in ps:
            assert _own(p, attr), f"{p.name} does not set {attr}"
            value = getattr(p, attr)
            if value is not None or attr not in nullable:
                kinds.add(type(value))
        assert len(kinds) <= 1, (attr, kinds)                    # same type in every profile
    for p in ps:
        assert p.mav_autopilot == autopilots.by_heartbeat(p.mav_autopilot).mav_autopilot
        for behaviour in (p.boot_mode, p.after_takeoff_mode, *p.arm_mode_switch.values(), *p.stream_modes,
                          *(p.setpoint_modes or ()), *p.attitude_only_modes, *p.target_ends_mode.values(),
                          *p.reposition_modes, *(p.armable_modes or ())):
            assert isinstance(p.custom_mode(behaviour), int)     # every behaviour it names, it can report


def test_every_profile_implements_every_profile_method():
    import inspect
    base = autopilots.AutopilotProfile
    abstract = [n for n, f in vars(base).items() if callable(f) and "raise NotImplementedError" in inspect.getsource(f)]
    assert {"mode_name", "custom_mode", "decode_mode", "default_stream_hz", "takeoff_alt_m"} <= set(abstract)
    for p in autopilots.profiles():
        missing = [n for n in abstract if getattr(type(p), n) is getattr(base, n)]
        assert not missing, f"{p.name} does not implement {missing}"
        rates = p.default_stream_hz(0)
        assert rates["HEARTBEAT"] == 1.0 and all(hz > 0 for hz in rates.values())


def test_register_refuses_incomplete_or_clashing_profiles():
    class Half(autopilots.AutopilotProfile):
        name = "half"
    with pytest.raises(ValueError, match="does not set") as e:
        autopilots.register(Half())
    assert "\n" not in str(e.value)

    class Clash(type(autopilots.by_name("px4"))):
        name = "clash"
    with pytest.raises(ValueError, match="already 'px4'"):
        autopilots.register(Clash())
    with pytest.raises(ValueError, match="--autopilot must be one of"):
        autopilots.by_name("inav")


# ------------------------------------------------------------------------------ a third autopilot, one module
TESTPILOT = '''
"""A fake third autopilot for tests/test_autopilots.py: one module, nothing else edited."""
import math

from quadlink.autopilots.base import AutopilotProfile, register
from quadlink.link import mavlink as ml

NAMES = {1: "HOVER", 2: "LIFTOFF", 3: "DESCEND", 4: "HOMEWARD", 5: "EXTERNAL"}
NUMBERS = {"HOLD": 1, "TAKEOFF": 2, "LAND": 3, "RTL": 4, "OFFBOARD": 5}


class TestPilot(AutopilotProfile):
    name = "testpilot"
    label = "TestPilot"
    mav_autopilot = ml.MAV_AUTOPILOT_AUTOQUAD
    sw_version = (0, 3, 1)
    caps = (ml.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | ml.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | ml.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | ml.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    home = (60.186, 24.828, 10.0)
    param_bytewise = False
    param_column = "px4"              # sim_vehicle's parameters under PX4's names and scales ...
    hover_thrust_param = "TP_THR_HOVER"   # ... but its hover thrust under a name of its own (param_name)
    offboard_loss_param = "COM_OF_LOSS_T"
    land_with_command = False         # lands by switching to DESCEND
    actuator_max_version = None
    thrust_meaning = "collective thrust 0..1"
    thrust_setup_params = ()
    boot_mode = "HOLD"
    after_takeoff_mode = "HOLD"
    arm_mode_switch = {}
    armable_modes = ("HOLD", "OFFBOARD")
    stream_modes = ("OFFBOARD",)
    setpoint_modes = None
    attitude_only_modes = ()
    position_frames = (ml.MAV_FRAME_LOCAL_NED,)
    rates_all_or_none = True
    thrust_min_as_thrust = 0.0
    target_ends_mode = {}
    reposition_hold_mode = "HOLD"
    reposition_modes = ()
    extra_sensor_health = 0
    request_data_stream = False
    mission_home_at_seq0 = False

    def param_name(self, pdef):
        return "TP_THR_HOVER" if pdef.px4 == "MPC_THR_HOVER" else pdef.px4

    def mode_name(self, custom_mode):
        return NAMES.get(custom_mode, f"TP{custom_mode}")

    def mode_key(self, custom_mode):
        return (int(custom_mode),)

    def set_mode_params(self, custom_mode):
        return (int(custom_mode),)

    def offboard_mode(self, gps=True):
        return NUMBERS["OFFBOARD"]

    def land_mode(self):
        return NUMBERS["LAND"]

    def hold_mode(self):
        return NUMBERS["HOLD"]

    def armable(self, custom_mode):
        return custom_mode in (NUMBERS["HOLD"], NUMBERS["OFFBOARD"])

    def custom_mode(self, mode):
        return NUMBERS[mode]

    def decode_mode(self, base_mode, custom_main, custom_sub):
        if not int(base_mode) & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return {n: b for b, n in NUMBERS.items()}.get(int(custom_main))

    def decode_set_mode(self, base_mode, custom_mode):
        return self.decode_mode(base_mode, custom_mode, 0)

    def base_mode(self, mode, armed):
        b = ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
        if mode == "OFFBOARD":
            b |= ml.MAV_MODE_FLAG_GUIDED_ENABLED
        return b | (ml.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)

    def default_stream_hz(self, link_index):
        return {"HEARTBEAT": 1.0, "ATTITUDE": 50.0, "LOCAL_POSITION_NED": 50.0, "EXTENDED_SYS_STATE": 2.0}

    def landed_disarm_delay_s(self, params):
        return 1.0

    def takeoff_alt_m(self, mode, param7, home_alt_m, default_alt_m):
        return param7 if math.isfinite(param7) and param7 >= 0.5 else default_alt_m


register(TestPilot())
'''


@pytest.fixture
def testpilot(tmp_path):
    """The third autopilot's module, importable here and (via PYTHONPATH) in child processes."""
    (tmp_path / "testpilot.py").write_text(TESTPILOT)
    sys.path.insert(0, str(tmp_path))
    try:
        mod = importlib.import_module("testpilot")
        yield tmp_path, mod
    finally:
        autopilots.unregister("testpilot")
        sys.modules.pop("testpilot", None)
        sys.path.remove(str(tmp_path))


def _hb(p, custom_mode, armed=False):
    base = CUSTOM | (ml.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return Heartbeat(_heartbeat_msg(p.mav_autopilot, base, custom_mode), 0.0)


def test_a_third_autopilot_module_is_detected_and_encoded(testpilot):
    _dir, mod = testpilot
    tp = autopilots.by_name("testpilot")
    assert "testpilot" in autopilots.names() and autopilots.by_heartbeat(ml.MAV_AUTOPILOT_AUTOQUAD) is tp
    v = detect.from_heartbeat(ml.MAV_AUTOPILOT_AUTOQUAD, 7, 1, ml.MAV_TYPE_QUADROTOR)
    assert v.profile is tp and v.label.startswith("TestPilot (version unknown), system 7")
    assert v.mode_name(v.offboard_mode()) == "EXTERNAL" and v.in_mode(5, v.offboard_mode())
    assert prearm_refusal(v, _hb(tp, 1), ml.MAV_LANDED_STATE_ON_GROUND) is None
    assert "DESCEND" in prearm_refusal(v, _hb(tp, 3), ml.MAV_LANDED_STATE_ON_GROUND)
    with pytest.raises(ValueError, match="HEARTBEAT says TestPilot"):
        detect.from_heartbeat(ml.MAV_AUTOPILOT_AUTOQUAD, 7, 1, 2, forced="px4")
    # outputs: actuator refused by the profile's rule, attitude accepted (it advertises SET_ATTITUDE_TARGET)
    v.version, v.capabilities = (0, 3, 1), tp.caps
    assert "TestPilot does not act on SET_ACTUATOR_CONTROL_TARGET" in outputs.get("actuator").refusal(v)
    assert outputs.get("attitude").refusal(v) is None
    # the vehicle side: behaviours <-> its numbers, its parameter encoding
    for behaviour, n in mod.NUMBERS.items():
        assert tp.custom_mode(behaviour) == n and tp.decode_mode(CUSTOM, *tp.set_mode_params(n), 0) == behaviour
    assert tp.encode_int(8) == 8.0 and tp.mode_label("LAND") == "DESCEND"


# A real-time flight on the wall clock: `realtime` (session 16's clean-clone pair, load 12-14: the vehicle's setpoint
# timeout took it out of EXTERNAL to HOVER).
@pytest.mark.realtime
@pytest.mark.process
def test_a_third_autopilot_flies_end_to_end(testpilot, proc):
    """sim_vehicle impersonates the new autopilot (its process imports the module) and an in-process `quadlink
    fly` detects it from HEARTBEAT, reads its hover thrust (under its own parameter name), arms, switches to its offboard mode, flies a 1 m step
    in lockstep and lands by its land mode: no other module knows 'testpilot'."""
    import os

    from conftest import PYTHON, REPO, free_udp_port
    from quadlink.offboard.flight import Flight, FlyConfig
    tmp, _mod = testpilot
    port = free_udp_port()
    boot = "import sys, testpilot; from sim_vehicle.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {"PYTHONPATH": os.pathsep.join(p for p in (str(tmp), str(REPO), os.environ.get("PYTHONPATH")) if p)}
    veh = proc([PYTHON, "-c", boot, "--autopilot", "testpilot", "--quiet", "--lockstep",
                "--out", f"udpout:127.0.0.1:{port}"], env=env)
    cfg = FlyConfig(connect=f"udpin:127.0.0.1:{port}", target=(1.0, 0.0, 1.0), hold_s=0.5, quiet=True,
                    heartbeat_timeout_s=15.0, step_timeout_s=30.0)
    res = Flight(cfg).run()
    assert veh.poll() is None, "the vehicle process died"
    assert res.code == 0, res.reason
    assert res.vehicle.autopilot == "testpilot" and res.vehicle.bundled_sim
    phases = [to for _t, _frm, to, _why, _w in res.transitions]
    assert phases[-4:] == ["land", "wait_landed", "disarm", "done"] or phases[-3:] == ["land", "wait_landed", "done"]
    whys = " | ".join(why for *_x, why, _w in res.transitions)
    assert "request EXTERNAL" in whys, whys
    end = res.log[-1]
    assert math.isfinite(end[0]) and len(res.log) > 100


def test_sim_vehicle_does_not_import_the_client():
    """The vehicle and the client share quadlink.autopilots / quadlink.outputs, never each other's modules."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "sim_vehicle"
    bad = []
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            bad += [f"{path.name}: {n}" for n in names if n.startswith("quadlink.offboard")]
    assert not bad, bad
