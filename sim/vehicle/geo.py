"""Local NED <-> geodetic conversion about a fixed origin (flat-earth, fine for a few km)."""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6378137.0


def ned_to_geo(
    north_m: float, east_m: float, down_m: float, lat0_deg: float, lon0_deg: float, alt0_amsl_m: float
) -> tuple[float, float, float]:
    """Local NED (metres from the origin) to (latitude deg, longitude deg, altitude AMSL m)."""
    lat = lat0_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_amsl_m - down_m


def geo_to_ned(
    lat_deg: float, lon_deg: float, alt_amsl_m: float, lat0_deg: float, lon0_deg: float, alt0_amsl_m: float
) -> tuple[float, float, float]:
    """Inverse of :func:`ned_to_geo`."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return north, east, alt0_amsl_m - alt_amsl_m
