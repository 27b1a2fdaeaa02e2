"""Geodetic (WGS-84 latitude/longitude, altitude AMSL) <-> local NED around an origin, flat-earth.

The equirectangular approximation about the origin, the one sim_vehicle uses for GLOBAL_POSITION_INT, so a
waypoint planned in latitude/longitude lands where the vehicle reports it. Its error grows with the square of
the distance (about 1 mm at 1 km from the origin in latitude, more near the poles); missions of a multicopter
offboard flight are hundreds of metres, well inside it.
"""
from __future__ import annotations

import math

EARTH_RADIUS_M = 6_378_137.0          # WGS-84 equatorial radius [m]


def ned_from_geodetic(lat_deg: float, lon_deg: float, alt_m: float,
                      lat0_deg: float, lon0_deg: float, alt0_m: float) -> tuple[float, float, float]:
    """(north_m, east_m, down_m) of a point relative to the origin (lat0, lon0, alt0); altitudes up-positive."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return north, east, -(alt_m - alt0_m)


def geodetic_from_ned(north_m: float, east_m: float, down_m: float,
                      lat0_deg: float, lon0_deg: float, alt0_m: float) -> tuple[float, float, float]:
    """Inverse of ned_from_geodetic: (lat_deg, lon_deg, alt_m)."""
    lat = lat0_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - down_m
