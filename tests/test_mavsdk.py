"""MAVSDK (4.x native binding) against sim_vehicle over real UDP: connect, health, arm, offboard, climb, move,
land, disarm. Issue 3; reference §4.3 for MAVSDK's behaviour. Generous timeouts, no speed assertions."""
import time

import pytest

from conftest import PYTHON, free_udp_port

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk not installed (pip install mavsdk, in the [test] extra)")


def wait_until(pred, timeout_s, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        v = pred()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_offboard_flight(proc, autopilot):
    """PX4: Offboard.start() = DO_SET_MODE main 6; ArduPilot: GUIDED (reference §4.3)."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Offboard, PositionNedYaw
    from mavsdk.plugins.telemetry import Telemetry

    port = free_udp_port()
    p = proc([PYTHON, "-m", "sim_vehicle", "--quiet", "--autopilot", autopilot, "--speedup", "2",
              "--out", f"udpout:127.0.0.1:{port}"])
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        drone.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = drone.first_autopilot(20.0)
        assert system is not None, "MAVSDK saw no autopilot"
        assert system.has_autopilot() and system.is_connected()
        from mavsdk import Autopilot, Vehicle
        assert system.autopilot_type() == (Autopilot.PX4 if autopilot == "px4" else Autopilot.ARDUPILOT)
        assert system.vehicle_type() == Vehicle.MULTICOPTER
        tel, act, ofb = Telemetry(system), Action(system), Offboard(system)
        h = wait_until(lambda: (lambda h: h if h.is_local_position_ok and h.is_armable and h.is_home_position_ok
                                else None)(tel.health()), 20, "healthy local position, home and armable")
        assert h.is_global_position_ok
        act.arm()
        wait_until(tel.armed, 10, "armed")
        ofb.set_position_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0))
        ofb.start()
        wait_until(lambda: tel.position_velocity_ned().position.down_m < -4.7, 30, "climb to 5 m")
        ofb.set_position_ned(PositionNedYaw(4.0, -3.0, -5.0, 90.0))
        wait_until(lambda: (lambda q: abs(q.north_m - 4) < 0.25 and abs(q.east_m + 3) < 0.25)(
            tel.position_velocity_ned().position), 30, "move to N 4, E -3")
        wait_until(lambda: abs(tel.attitude_euler().yaw_deg - 90.0) < 3.0, 10, "yaw 90 deg")
        assert ofb.is_active()
        act.land()
        wait_until(lambda: not tel.armed(), 60, "land and auto-disarm")
        wait_until(lambda: not tel.in_air(), 10, "in_air false")
        assert tel.position_velocity_ned().position.down_m > -0.05
    finally:
        drone.destroy()
    assert p.poll() is None, "sim_vehicle died"


def test_mavsdk_action_takeoff_goto_rtl(proc):
    """MAVSDK's Action plugin: takeoff (MIS_TAKEOFF_ALT via set_takeoff_altitude), goto_location
    (MAV_CMD_DO_REPOSITION), return_to_launch, auto-disarm, and arming again afterwards."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    port = free_udp_port()
    p = proc([PYTHON, "-m", "sim_vehicle", "--quiet", "--speedup", "3", "--out", f"udpout:127.0.0.1:{port}",
              "--param", "RTL_RETURN_ALT=8"])
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        drone.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = drone.first_autopilot(20.0)
        assert system is not None
        tel, act = Telemetry(system), Action(system)
        wait_until(lambda: tel.health().is_armable and tel.health().is_home_position_ok, 20, "armable")
        home = tel.home()
        act.set_takeoff_altitude(4.0)
        assert act.get_takeoff_altitude() == pytest.approx(4.0)
        act.arm()
        act.takeoff()
        wait_until(lambda: tel.position().relative_altitude_m > 3.8, 30, "takeoff to 4 m")
        lat, lon = home.latitude_deg + 5.0 / 111_320.0, home.longitude_deg      # ~5 m north
        act.goto_location(lat, lon, home.absolute_altitude_m + 6.0, 0.0)
        wait_until(lambda: (lambda q: abs(q.north_m - 5.0) < 0.3 and abs(q.down_m + 6.0) < 0.3)(
            tel.position_velocity_ned().position), 30, "goto 5 m north at 6 m")
        act.return_to_launch()
        wait_until(lambda: not tel.armed(), 90, "RTL, land, disarm")
        pos = tel.position_velocity_ned().position
        assert abs(pos.north_m) < 0.5 and abs(pos.east_m) < 0.5 and pos.down_m > -0.05
        act.arm()                                  # MAVSDK switches RTL -> Hold first; then arming works again
        wait_until(tel.armed, 10, "armed again")
    finally:
        drone.destroy()
    assert p.poll() is None, "sim_vehicle died"
