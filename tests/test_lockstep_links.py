"""Lockstep on a vehicle with a controller link and a GCS link (real UDP, two processes' worth of sockets): the
frame goes to every link until the controller answers, then only to the controller's link; the GCS link gets
its own stream rates (PX4 NORMAL link: ATTITUDE 15 Hz, LOCAL_POSITION_NED 1 Hz of vehicle time), and each frame
arrives as one datagram."""
from __future__ import annotations

import time

import pytest

from conftest import free_udp_port
from quadlink.link import MavConnection
from faultkit import VehicleProc
from test_security_vehicle import FrameController


# Judged on wall time (lockstep frames per wall second / the vehicle's 1 s wall lockstep timeout): realtime (session 15's clean-clone pair, load 11-14, failed it).
@pytest.mark.realtime
def test_frames_only_on_the_answering_link_gcs_at_its_rates(tmp_path):
    port, gport = free_udp_port(), free_udp_port()
    ctl = FrameController(port)
    gcs = MavConnection(f"udpin:127.0.0.1:{gport}", 255, 190)
    veh = VehicleProc(tmp_path, "--lockstep", "--out", f"udpout:127.0.0.1:{port}", "--out",
                      f"udpout:127.0.0.1:{gport}")
    try:
        veh.wait_started()
        # before any answer: the (1 s wall) re-sent frame reaches the GCS link too
        t_end = time.monotonic() + 3.0
        seen_frame = False
        while time.monotonic() < t_end and not seen_frame:
            seen_frame = any(m.get_type() == "ACTUATOR_OUTPUT_STATUS" for m in gcs.poll(0.05))
        assert seen_frame, "no lockstep frame on the GCS link before the controller answered"
        ctl.pump(0.5)                                           # start lockstep, discard the GCS's backlog
        gcs.poll(0.0)
        dgrams0 = ctl.c.stats.rx_datagrams
        frames0 = len(ctl.answered)
        att, lpn, aos = [], [], 0
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            ctl.pump(0.02)
            for m in gcs.poll(0.0):
                t = m.get_type()
                if t == "ATTITUDE":
                    att.append(m.time_boot_ms)
                elif t == "LOCAL_POSITION_NED":
                    lpn.append(m.time_boot_ms)
                elif t == "ACTUATOR_OUTPUT_STATUS":
                    aos += 1
        frames = len(ctl.answered) - frames0
        assert frames > 100, f"lockstep did not run: {frames} frames answered"
        # one datagram per frame on the controller's link (plus the odd HEARTBEAT-only or stream datagram: none,
        # streams ride in the frame's datagram)
        assert ctl.c.stats.rx_datagrams - dgrams0 <= frames + 5, (ctl.c.stats.rx_datagrams - dgrams0, frames)
        # the GCS link: no frames, ATTITUDE at 15 Hz of vehicle time, LOCAL_POSITION_NED at 1 Hz
        assert aos == 0
        span_s = (att[-1] - att[0]) / 1000.0
        assert span_s > 0.5, span_s
        rate = (len(att) - 1) / span_s
        assert 12.0 <= rate <= 18.0, f"GCS ATTITUDE at {rate:.1f} Hz of vehicle time (PX4 NORMAL: 15 Hz)"
        assert len(lpn) <= span_s * 1.0 + 2, (len(lpn), span_s)
    finally:
        veh.stop()
        ctl.close()
        gcs.close()
