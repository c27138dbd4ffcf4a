"""The bridge's translation both ways: macros to autopilot set points, MAVLink to a
measurement."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

from app.telemetry_schemas import MeasurementIn
from services.vessel.mavlink_telemetry import measurement
from services.vessel.setpoints import VELOCITY_YAW_RATE_MASK, rover_setpoints, sub_sticks


def test_rover_set_points_are_the_macros_steady_motion() -> None:
    sp = rover_setpoints()
    assert 0.6 < sp["move_forward"].vx < 1.0 and sp["move_forward"].yaw_rate == 0.0
    assert sp["move_backward"].vx < 0
    assert sp["turn_left"].yaw_rate < 0 < sp["turn_right"].yaw_rate  # NED: + is clockwise
    assert abs(sp["turn_right"].yaw_rate - 0.35) < 0.03 and sp["stabilize"].vx == 0.0
    # velocity and yaw rate used; position, acceleration, yaw ignored
    used = {8: "vx", 16: "vy", 32: "vz", 2048: "yaw_rate"}
    assert all(not VELOCITY_YAW_RATE_MASK & bit for bit in used)


def test_sub_sticks_point_the_way_the_macro_pushes() -> None:
    st = sub_sticks()
    assert st["stabilize"].x == 0 and st["stabilize"].z == 500
    assert st["move_forward"].x > 0 > st["move_backward"].x
    assert st["sway_right"].y > 0 > st["sway_left"].y
    assert st["ascend"].z > 500 > st["descend"].z
    assert st["turn_right"].r > 0 > st["turn_left"].r
    for s in st.values():
        assert all(-1000 <= v <= 1000 for v in (s.x, s.y, s.r)) and 0 <= s.z <= 1000


def test_mavlink_messages_become_a_valid_measurement() -> None:
    gpi = mav.MAVLink_global_position_int_message(
        1000, 589700000, 57300000, 0, -4200, 50, -20, 10, 9000
    )
    att = mav.MAVLink_attitude_message(1000, 0.01, -0.02, 1.571, 0.001, 0.002, 0.05)
    batt = mav.MAVLink_sys_status_message(0, 0, 0, 0, 16000, 0, 87, 0, 0, 0, 0, 0, 0)
    latest = {"GLOBAL_POSITION_INT": gpi, "ATTITUDE": att, "SYS_STATUS": batt}
    asv = measurement(latest, "asv")
    assert asv["lat"] == 58.97 and asv["lon"] == 5.73 and asv["heading_deg"] == 90.0
    assert asv["velocity_ned_m_s"] == [0.5, -0.2] and asv["battery_remaining_pct"] == 87.0
    MeasurementIn(**asv)  # the service accepts it as it is
    auv = measurement(latest, "auv")
    assert auv["depth_m"] == 4.2 and auv["velocity_ned_m_s"] == [0.5, -0.2, 0.1]
    assert auv["roll_rad"] == 0.01 and math.isclose(auv["pitch_rate_rad_s"], 0.002)
    MeasurementIn(**auv)
    unknown = mav.MAVLink_global_position_int_message(1, 0, 0, 0, 0, 0, 0, 0, 65535)
    assert measurement({**latest, "GLOBAL_POSITION_INT": unknown}, "asv")["heading_deg"] == (
        math.degrees(1.571) % 360
    )
