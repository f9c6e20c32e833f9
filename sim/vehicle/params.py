"""The simulated vehicle's parameter set (PX4 names and types) and PX4's PARAM_VALUE encoding.

PX4 sends integer parameters *bytewise* (the int32's bytes reinterpreted as the float field,
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``); :func:`encode_value` / :func:`decode_value` do
the same. On PARAM_SET an integer also arrives C-cast (``4.0``) from some clients; both are accepted.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9

# COM_OBL_RC_ACT values (PX4 commander_params.c; PX4's default and this vehicle's: 0 = Position).
OBL_POSITION = 0
OBL_ALTITUDE = 1
OBL_STABILIZED = 2
OBL_RETURN = 3
OBL_LAND = 4
OBL_HOLD = 5
OBL_TERMINATE = 6
OBL_DISARM = 7


@dataclass
class Param:
    """One parameter: name (<= 16 chars), MAV_PARAM_TYPE, value, allowed range."""

    name: str
    ptype: int
    value: float
    min_value: float = -math.inf
    max_value: float = math.inf

    @property
    def is_int(self) -> bool:
        """True for INT32 parameters."""
        return self.ptype == MAV_PARAM_TYPE_INT32


def encode_value(param: Param) -> float:
    """The PARAM_VALUE ``param_value`` field for ``param`` (bytewise for integers, like PX4)."""
    if param.is_int:
        value: float = struct.unpack("<f", struct.pack("<i", int(param.value)))[0]
        return value
    return float(param.value)


def decode_value(raw: float, ptype: int) -> float | None:
    """Decode a PARAM_SET ``param_value`` of type ``ptype``; ``None`` if it is not a valid value."""
    if ptype == MAV_PARAM_TYPE_INT32:
        if math.isfinite(raw) and raw == int(raw) and abs(raw) < 2**24:
            return float(int(raw))  # C-cast encoding (small integers are never bytewise-integral)
        as_int: int = struct.unpack("<i", struct.pack("<f", raw))[0]
        return float(as_int)
    if ptype == MAV_PARAM_TYPE_REAL32:
        return float(raw) if math.isfinite(raw) else None
    return None


class ParamStore:
    """Ordered parameter set with typed, range-checked updates."""

    def __init__(self, params: list[Param]) -> None:
        self._params: dict[str, Param] = {p.name: p for p in params}
        self._order: list[str] = [p.name for p in params]

    def __contains__(self, name: object) -> bool:
        return name in self._params

    def __len__(self) -> int:
        return len(self._order)

    def names(self) -> list[str]:
        """Parameter names in index order."""
        return list(self._order)

    def get(self, name: str) -> Param:
        """The parameter called ``name`` (``KeyError`` if unknown)."""
        return self._params[name]

    def by_index(self, index: int) -> Param | None:
        """The parameter at ``index`` or ``None``."""
        if 0 <= index < len(self._order):
            return self._params[self._order[index]]
        return None

    def index_of(self, name: str) -> int:
        """Index of parameter ``name``."""
        return self._order.index(name)

    def value(self, name: str) -> float:
        """Current value of ``name``."""
        return self._params[name].value

    def int_value(self, name: str) -> int:
        """Current value of ``name`` as int."""
        return int(self._params[name].value)

    def snapshot(self) -> dict[str, float]:
        """All values by name (a copy)."""
        return {n: self._params[n].value for n in self._order}

    def set(self, name: str, value: float) -> bool:
        """Set ``name`` to ``value`` (rounded for INT32); False if unknown, non-finite or out of range."""
        param = self._params.get(name)
        if param is None or not math.isfinite(value):
            return False
        if param.is_int:
            value = float(round(value))
        if not (param.min_value <= value <= param.max_value):
            return False
        param.value = value
        return True


def default_params(
    *,
    sysid: int,
    takeoff_alt_m: float,
    offboard_loss_timeout_s: float,
    offboard_loss_action: int,
    acceptance_radius_m: float,
    max_speed_m_s: float,
    max_accel_m_s2: float,
    max_climb_m_s: float,
    max_descent_m_s: float,
    max_vert_accel_m_s2: float,
    takeoff_speed_m_s: float,
    land_speed_m_s: float,
    max_yaw_rate_deg_s: float,
    disarm_land_s: float,
    disarm_preflight_s: float,
    rtl_return_alt_m: float,
) -> ParamStore:
    """The simulated vehicle's parameters with PX4 names/types and the given initial values."""
    f, i = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT32
    return ParamStore(
        [
            Param("COM_DISARM_LAND", f, disarm_land_s, -1.0, 20.0),
            Param("COM_DISARM_PRFLT", f, disarm_preflight_s, -1.0, 30.0),
            Param("COM_OBL_RC_ACT", i, float(offboard_loss_action), 0, 7),
            Param("COM_OF_LOSS_T", f, offboard_loss_timeout_s, 0.0, 60.0),
            Param("MAV_SYS_ID", i, float(sysid), 1, 255),
            Param("MIS_TAKEOFF_ALT", f, takeoff_alt_m, 0.0, 80.0),
            Param("MPC_ACC_DOWN_MAX", f, max_vert_accel_m_s2, 0.1, 15.0),
            Param("MPC_ACC_HOR", f, max_accel_m_s2, 0.1, 15.0),
            Param("MPC_ACC_UP_MAX", f, max_vert_accel_m_s2, 0.1, 15.0),
            Param("MPC_LAND_SPEED", f, land_speed_m_s, 0.1, 5.0),
            Param("MPC_TKO_SPEED", f, takeoff_speed_m_s, 0.1, 5.0),
            Param("MPC_XY_P", f, 0.95, 0.0, 2.0),
            Param("MPC_XY_VEL_MAX", f, max_speed_m_s, 0.1, 20.0),
            Param("MPC_YAWRAUTO_MAX", f, max_yaw_rate_deg_s, 1.0, 360.0),
            Param("MPC_Z_P", f, 1.0, 0.0, 1.5),
            Param("MPC_Z_VEL_MAX_DN", f, max_descent_m_s, 0.1, 8.0),
            Param("MPC_Z_VEL_MAX_UP", f, max_climb_m_s, 0.1, 8.0),
            Param("NAV_ACC_RAD", f, acceptance_radius_m, 0.05, 200.0),
            Param("RTL_RETURN_ALT", f, rtl_return_alt_m, 0.0, 150.0),
        ]
    )
