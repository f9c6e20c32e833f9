"""PX4 flight-mode table: names, (main, sub) modes and the HEARTBEAT ``custom_mode`` encoding.

Pure module (standard library only) shared by the simulated vehicle and the planner.

PX4 packs its mode into ``HEARTBEAT.custom_mode`` as ``main << 16 | sub << 24`` (see PX4's
``px4_custom_mode.h``). Mode names follow PX4's own naming (``AUTO.LOITER`` is what QGroundControl
shows as "Hold").
"""

from __future__ import annotations

from dataclasses import dataclass

# MAV_MODE_FLAG bits (MAVLink common.xml) used in HEARTBEAT.base_mode.
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_TEST_ENABLED = 2
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_HIL_ENABLED = 32
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128

_AUTO_FLAGS = MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
_MANUAL_STAB = MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED


@dataclass(frozen=True)
class Px4Mode:
    """One PX4 flight mode.

    Attributes:
        name: PX4 name, e.g. ``"AUTO.LOITER"``.
        main: PX4 custom main mode.
        sub: PX4 custom sub mode (0 when the main mode has none).
        base_flags: HEARTBEAT base_mode flags PX4 sets for this mode (without SAFETY_ARMED).
        mavsdk_name: name of the matching ``mavsdk.telemetry.FlightMode`` member.
    """

    name: str
    main: int
    sub: int
    base_flags: int
    mavsdk_name: str

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode`` value of this mode."""
        return encode_custom_mode(self.main, self.sub)


MODES: tuple[Px4Mode, ...] = (
    Px4Mode("MANUAL", 1, 0, MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, "MANUAL"),
    Px4Mode("ALTCTL", 2, 0, _MANUAL_STAB, "ALTCTL"),
    Px4Mode("POSCTL", 3, 0, _MANUAL_STAB | MAV_MODE_FLAG_GUIDED_ENABLED, "POSCTL"),
    Px4Mode("AUTO.READY", 4, 1, _AUTO_FLAGS, "READY"),
    Px4Mode("AUTO.TAKEOFF", 4, 2, _AUTO_FLAGS, "TAKEOFF"),
    Px4Mode("AUTO.LOITER", 4, 3, _AUTO_FLAGS, "HOLD"),
    Px4Mode("AUTO.MISSION", 4, 4, _AUTO_FLAGS, "MISSION"),
    Px4Mode("AUTO.RTL", 4, 5, _AUTO_FLAGS, "RETURN_TO_LAUNCH"),
    Px4Mode("AUTO.LAND", 4, 6, _AUTO_FLAGS, "LAND"),
    Px4Mode("AUTO.FOLLOW_TARGET", 4, 8, _AUTO_FLAGS, "FOLLOW_ME"),
    Px4Mode("ACRO", 5, 0, MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, "ACRO"),
    Px4Mode("OFFBOARD", 6, 0, _AUTO_FLAGS, "OFFBOARD"),
    Px4Mode("STABILIZED", 7, 0, _MANUAL_STAB, "STABILIZED"),
)

BY_NAME: dict[str, Px4Mode] = {m.name: m for m in MODES}
BY_MAIN_SUB: dict[tuple[int, int], Px4Mode] = {(m.main, m.sub): m for m in MODES}

# Convenience aliases accepted by :func:`mode_by_name` (case-insensitive).
ALIASES: dict[str, str] = {
    "HOLD": "AUTO.LOITER",
    "LOITER": "AUTO.LOITER",
    "TAKEOFF": "AUTO.TAKEOFF",
    "LAND": "AUTO.LAND",
    "RTL": "AUTO.RTL",
    "RETURN": "AUTO.RTL",
    "RETURN_TO_LAUNCH": "AUTO.RTL",
    "MISSION": "AUTO.MISSION",
    "POSITION": "POSCTL",
    "ALTITUDE": "ALTCTL",
}


def encode_custom_mode(main: int, sub: int = 0) -> int:
    """Return PX4's HEARTBEAT ``custom_mode`` for ``(main, sub)``: ``main << 16 | sub << 24``."""
    if not (0 <= main <= 255 and 0 <= sub <= 255):
        raise ValueError(f"PX4 main/sub mode out of range: {main}/{sub}")
    return (main << 16) | (sub << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """Split a HEARTBEAT ``custom_mode`` into PX4 ``(main, sub)``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_by_name(name: str) -> Px4Mode:
    """Look a mode up by PX4 name or alias (case-insensitive); raise ``KeyError`` if unknown."""
    key = name.strip().upper()
    key = ALIASES.get(key, key)
    return BY_NAME[key]


def mode_from_main_sub(main: int, sub: int) -> Px4Mode | None:
    """Return the mode with PX4 ``(main, sub)``, or ``None``.

    Main modes without sub modes (everything except AUTO) match whatever ``sub`` says, as PX4 does.
    """
    if main != 4:
        sub = 0
    return BY_MAIN_SUB.get((main, sub))


def mode_from_custom_mode(custom_mode: int) -> Px4Mode | None:
    """Decode a HEARTBEAT ``custom_mode`` into a :class:`Px4Mode` (``None`` if unknown)."""
    return mode_from_main_sub(*decode_custom_mode(custom_mode))


def mode_name(custom_mode: int) -> str:
    """PX4 name of a HEARTBEAT ``custom_mode`` (``"UNKNOWN"`` if not in the table)."""
    mode = mode_from_custom_mode(custom_mode)
    return mode.name if mode is not None else "UNKNOWN"


def heartbeat_base_mode(mode: Px4Mode, armed: bool) -> int:
    """HEARTBEAT ``base_mode`` PX4 reports for ``mode``: CUSTOM_MODE_ENABLED, mode flags, SAFETY_ARMED."""
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mode.base_flags
    if armed:
        base |= MAV_MODE_FLAG_SAFETY_ARMED
    return base


def do_set_mode_params(name: str, armed: bool = False) -> tuple[float, float, float]:
    """``(param1, param2, param3)`` of ``MAV_CMD_DO_SET_MODE`` (176) that selects PX4 mode ``name``."""
    mode = mode_by_name(name)
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return float(base), float(mode.main), float(mode.sub)
