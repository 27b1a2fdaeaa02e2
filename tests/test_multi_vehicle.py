"""Several vehicles (issue 13): `sim-vehicle --instance N` follows PX4 SITL's multi-vehicle convention, and three
vehicles fly at once, each from its own quadlink on its own port, to different targets, while one ground station
port hears all three."""
from __future__ import annotations

import json
import subprocess
import time

from conftest import PYTHON, free_udp_port
from flyhelpers import LineReader
from quadlink.link import MavConnection
from sim_vehicle.cli import build_parser, instance_outs, make_config


def test_instance_n_takes_px4_sitl_ids_and_ports():
    for n in (0, 1, 2, 7):
        cfg = make_config(build_parser().parse_args(["--instance", str(n)]))
        assert cfg.sysid == n + 1
        assert cfg.outs == (f"udpout:127.0.0.1:{14540 + n}", "udpout:127.0.0.1:14550") == instance_outs(n)
    cfg = make_config(build_parser().parse_args(["--instance", "3", "--sysid", "42"]))
    assert cfg.sysid == 42                      # an explicit id wins


def test_three_vehicles_fly_at_once_and_one_gcs_sees_them_all(proc, tmp_path):
    gcs_port = free_udp_port()
    gcs = MavConnection(f"udpin:127.0.0.1:{gcs_port}", 255, 190)
    targets = {0: ("2", "0", "-2"), 1: ("0", "2", "-3"), 2: ("-1", "-1", "-1.5")}
    flights = {}
    try:
        for n, tgt in targets.items():
            port = free_udp_port()
            f = proc([PYTHON, "-m", "quadlink", "fly", "--connect", f"udpin:127.0.0.1:{port}", "--frame", "ned",
                      "--target", *tgt, "--hold", "1", "--out", str(tmp_path / f"v{n}"), "--no-plots"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            flights[n] = (f, LineReader(f.stderr))
            time.sleep(0.2)
            proc([PYTHON, "-m", "sim_vehicle", "--instance", str(n), "--quiet", "--lockstep",
                  "--out", f"udpout:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{gcs_port}",
                  "--param", "MPC_LAND_SPEED=3", "--param", "COM_DISARM_LAND=0.5"])
        seen: set = set()
        deadline = time.monotonic() + 60.0
        while len(seen) < 3 and time.monotonic() < deadline:
            for m in gcs.poll(0.05):
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    seen.add(m.get_srcSystem())
        assert seen == {1, 2, 3}, f"the GCS port heard systems {sorted(seen)}"
        for n, (f, err) in flights.items():
            code = f.wait(180)
            assert code == 0, f"vehicle {n}: quadlink fly exited {code}:\n{err.text()}"
    finally:
        gcs.close()
    # each flew its own step: every axis ended at its own target, without overshoot to speak of
    # (metrics in the paper frame: x N, y W, z up)
    for n, tgt in targets.items():
        m = json.loads((tmp_path / f"v{n}" / "metrics.json").read_text())
        north, east, down = (float(v) for v in tgt)
        for ax, d in (("x", north), ("y", -east), ("z", -down)):
            assert abs(m["final_offset"][ax] - d) <= 0.1, f"vehicle {n} axis {ax}: ended {m['final_offset'][ax]} for {d}"
            if abs(d) > 0.5:
                assert m[ax]["overshoot_pct"] < 10.0, f"vehicle {n} axis {ax}: {m[ax]}"
