"""`quadlink fly`: the paper's SMC as an offboard controller over MAVLink, one module per capability
(MAVSDK-style):

    telemetry.py  NED/FRD telemetry -> paper state (via quadlink.core.frames), freshness, vehicle time base
    commands.py   COMMAND_LONG with COMMAND_ACK wait, retries, confirmation increment
    params.py     PARAM_REQUEST_READ / PARAM_SET client (MPC_THR_HOVER, GUID_OPTIONS, ...)
    offboard.py   setpoint encoding for the attitude / rates / actuator outputs (quadlink.outputs' encoders)
    detect.py     which autopilot profile (quadlink.autopilots) from HEARTBEAT, + AUTOPILOT_VERSION
    safety.py     stale telemetry, geofence box/ceiling, pre-arm checks, Ctrl-C
    flight.py     the state machine (one log line per transition) and the event loop
    report.py     metrics.json / internals / plots from the flown telemetry

Protocol facts follow docs/mavlink-reference.md (cited by section as "reference §N").
"""
