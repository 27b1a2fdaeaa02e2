"""Paths for `quadlink fly` and the Python API: waypoint files, QGroundControl plans, missions downloaded from
the vehicle, and analytic trajectories (circle, figure 8) with their velocity and acceleration.

Everything here is in NED metres *relative to the start* (the vehicle's position when the flight begins), the
frame a PX4 or MAVSDK user writes targets in; the offboard side adds the start and converts to the paper frame
at the one frame boundary (quadlink.core.frames).

    legs = load_waypoints_csv("square.csv")          # -> [Waypoint(north_m, east_m, down_m, yaw_deg, hold_s)]
    legs = load_plan("survey.plan")                  # QGroundControl plan's mission items
    traj = parse_trajectory("circle:radius=2,period=8")
    p = traj.sample(t_s)                             # -> PathSample(pos_ned_m, vel_ned_m_s, acc_ned_m_s2, yaw_rad)
"""
from quadlink.paths.geo import EARTH_RADIUS_M, geodetic_from_ned, ned_from_geodetic
from quadlink.paths.trajectory import TRAJECTORIES, Circle, Figure8, PathSample, parse_trajectory
from quadlink.paths.waypoints import PathError, Waypoint, load_plan, load_waypoints_csv, waypoints_from_mission

__all__ = ["EARTH_RADIUS_M", "TRAJECTORIES", "Circle", "Figure8", "PathError", "PathSample", "Waypoint",
           "geodetic_from_ned", "load_plan", "load_waypoints_csv", "ned_from_geodetic", "parse_trajectory",
           "waypoints_from_mission"]
