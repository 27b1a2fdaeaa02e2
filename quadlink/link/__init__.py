"""The shared MAVLink link layer of quadlink and sim_vehicle.

    from quadlink.link import MavConnection, parse_endpoint, parse_signing_key, LinkError, mavlink
    conn = MavConnection("udpin:127.0.0.1:14540", source_system=1, source_component=1)
    conn.send(conn.mav.heartbeat_encode(...)); msgs = conn.poll(0.01)

`mavlink` is the pymavlink dialect module used on the wire (ardupilotmega, MAVLink 2); import message
constants from it rather than importing pymavlink yourself, so MAVLINK20 is set first.
"""
from quadlink.link.connection import LinkStats, MavConnection, mavlink
from quadlink.link.endpoint import Endpoint, LinkError, parse_endpoint
from quadlink.link.signing import SigningState, parse_signing_key, signing_timestamp_now
from quadlink.link.tlog import TlogWriter

__all__ = ["Endpoint", "LinkError", "LinkStats", "MavConnection", "TlogWriter", "mavlink", "parse_endpoint",
           "parse_signing_key", "signing_timestamp_now", "SigningState"]
