"""The replan's ``measurement`` from the latest MAVLink messages (field by field as
``docs/api.md`` lists them).

``GLOBAL_POSITION_INT``: lat/lon degE7, ``relative_alt`` mm (AUV depth = minus it), ``vx, vy,
vz`` cm/s NED over ground, ``hdg`` cdeg (65535 unknown: the ATTITUDE yaw is used).
``ATTITUDE``: roll, pitch, yaw rad; rollspeed, pitchspeed, yawspeed rad/s. ``BATTERY_STATUS``
or ``SYS_STATUS``: ``battery_remaining`` % (-1 unknown).
"""

from __future__ import annotations

import math

HDG_UNKNOWN = 65535


class TelemetryMissingError(RuntimeError):
    """A message the measurement needs has not arrived yet."""


def measurement(latest: dict[str, object], platform: str) -> dict:
    """The ``measurement`` body from ``latest`` (message type -> the last message of it)."""
    gpi, att = latest.get("GLOBAL_POSITION_INT"), latest.get("ATTITUDE")
    if gpi is None or att is None:
        raise TelemetryMissingError("no GLOBAL_POSITION_INT and ATTITUDE from the vehicle yet")
    hdg = gpi.hdg
    heading = hdg / 100.0 if hdg != HDG_UNKNOWN else math.degrees(att.yaw) % 360.0
    m: dict = {
        "lat": gpi.lat / 1e7,
        "lon": gpi.lon / 1e7,
        "heading_deg": heading % 360.0,
        "velocity_ned_m_s": [gpi.vx / 100.0, gpi.vy / 100.0],
        "yaw_rate_rad_s": att.yawspeed,
    }
    if platform == "auv":
        m["depth_m"] = -gpi.relative_alt / 1000.0
        m["velocity_ned_m_s"].append(gpi.vz / 100.0)
        m.update(
            roll_rad=att.roll,
            pitch_rad=att.pitch,
            roll_rate_rad_s=att.rollspeed,
            pitch_rate_rad_s=att.pitchspeed,
        )
    for name in ("BATTERY_STATUS", "SYS_STATUS"):
        msg = latest.get(name)
        if msg is not None and 0 <= msg.battery_remaining <= 100:
            m["battery_remaining_pct"] = float(msg.battery_remaining)
            break
    return m
