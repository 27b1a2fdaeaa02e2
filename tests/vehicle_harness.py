"""sim_vehicle in-process over real UDP on 127.0.0.1, driven by the test's own simulated time (fast, deterministic):
the harness shared by tests/test_vehicle.py, test_vehicle_flight.py and test_inner_vehicle.py.

Harness: Vehicle with one udpin link on a free port; a pymavlink-based client (quadlink.link) as GCS/offboard.
"""
import pytest

from quadlink.link import MavConnection, mavlink as ml
from sim_vehicle.vehicle import Config, Vehicle

NAN = float("nan")


class Harness:
    def __init__(self, autopilot="px4", **cfg):
        self.v = Vehicle(Config(autopilot=autopilot, outs=("udpin:127.0.0.1:0",), quiet=True, **cfg))
        port = self.v.links[0].local_address[1]
        self.c = MavConnection(f"udpout:127.0.0.1:{port}", 255, 190)
        self.got = []
        self.send(self.c.mav.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def send(self, msg):
        self.c.send(msg)
        self.pump(0.02)

    def pump(self, wait=0.0):
        self.v.poll_links(wait)
        self.got += self.c.poll(0.005)

    def run(self, seconds, stream=None):
        """Advance simulated time; `stream()` (if given) returns a setpoint to send each 50 ms (20 Hz)."""
        v = self.v
        n = int(round(seconds * 1e6 / v.period_us))
        every = max(1, int(50_000 / v.period_us))
        for i in range(n):
            if stream is not None and i % every == 0:
                self.c.send(stream())
            v.advance_period()
            v.send_due()
            if i % every == 0:
                self.pump()
        self.pump()

    def take(self, type_, cond=None):
        self.pump(0.01)
        out = [m for m in self.got if m.get_type() == type_ and (cond is None or cond(m))]
        self.got = [m for m in self.got if m not in out]
        return out

    def cmd(self, command, *p, target=1):
        p = list(p) + [0.0] * (7 - len(p))
        self.send(self.c.mav.command_long_encode(target, 1, command, 0, *p))
        acks = self.take("COMMAND_ACK", lambda m: m.command == command)
        return acks[-1].result if acks else None

    def heartbeat(self):
        self.v.send_due()              # a pending (mode/arm change) heartbeat goes out with the next telemetry
        hb = self.take("HEARTBEAT")
        return hb[-1] if hb else None

    def close(self):
        self.c.close()
        self.v.close()


@pytest.fixture
def px4():
    h = Harness("px4")
    yield h
    h.close()


@pytest.fixture
def ap():
    h = Harness("ardupilot")
    yield h
    h.close()


def pos_sp(h, n, e, d, yaw=0.0, mask=0x09F8):
    return h.c.mav.set_position_target_local_ned_encode(0, 1, 1, ml.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                                                        0, 0, 0, 0, 0, 0, yaw, 0)


def att_sp(h, q=(1, 0, 0, 0), thrust=0.5, mask=7):
    return h.c.mav.set_attitude_target_encode(0, 1, 1, mask, q, 0, 0, 0, thrust)


def z_up(h):
    return h.v.physics.x[6]
