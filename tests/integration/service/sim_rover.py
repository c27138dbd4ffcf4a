"""An ArduRover stand-in on MAVLink over UDP: the truth simulator's Blueboat behind a small
GUIDED-mode speed and turn-rate controller, in real time.

It speaks what the bridge needs of ArduRover: HEARTBEAT (1 Hz, MAV_TYPE_SURFACE_BOAT,
ArduPilot, its custom mode and armed flag), GLOBAL_POSITION_INT and ATTITUDE (10 Hz), SET_MODE,
COMMAND_LONG arm / set-message-interval (with COMMAND_ACK), and SET_POSITION_TARGET_LOCAL_NED
velocity + yaw rate targets, dropped after 3 s without a new one as ``Rover/mode_guided.cpp``
does. Outside GUIDED it holds still (no thrust).
"""

from __future__ import annotations

import math
import threading
import time

import torch
from pymavlink import mavutil

from models.dynamics.integrate import TRUTH_DT, rk4_step
from models.dynamics.macros import make_vehicle
from services.domain import Mission
from services.geo import LocalFrame

GUIDED, HOLD, MANUAL = 15, 4, 0
GUIDED_TIMEOUT_S = 3.0
SPEED_GAIN = 30.0  # N per m/s of surge error (ours: ArduRover's throttle P, tuned by hand)


class SimRover(threading.Thread):
    def __init__(self, port: int, mission: Mission, step_s: float = 0.02) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
        )
        self.veh = make_vehicle("asv").double()
        self.p = self.veh.params
        self.x = self.veh.rest_state(torch.tensor(mission.start, dtype=torch.float64))
        self.forcing = mission.environment.dynamics().forcing(torch.float64)
        self.frame = LocalFrame(mission.origin.lat, mission.origin.lon)
        self.step_s = step_s
        self.mode, self.armed = MANUAL, False
        self.target = (0.0, 0.0)  # surge m/s, yaw rate rad/s
        self.target_at = -math.inf
        self.targets = 0
        self.max_gap_s = 0.0  # the longest silence between two targets
        self.modes: list[int] = []
        self.halt = threading.Event()
        self.lock = threading.Lock()

    @property
    def position(self) -> list[float]:
        with self.lock:
            return self.x[:2].tolist()

    def _commands(self) -> torch.Tensor:
        """Thruster commands for the target: surge force feed-forward (the surge damping at
        that speed) plus P on the speed error; the yaw demand the Blueboat's own rate loop
        turns into the set turn rate (``blueboat.turn_rate_set``)."""
        live = self.mode == GUIDED and time.monotonic() - self.target_at < GUIDED_TIMEOUT_S
        u_set, r_set = self.target if live else (0.0, 0.0)
        if not live or not self.armed:
            return torch.zeros(2, dtype=torch.float64)
        u = float(self.x[3])
        X = -self.p.X_u_low * u_set + SPEED_GAIN * (u_set - u)
        N = r_set / self.p.turn_rate_per_nm
        tp = 0.5 * (X + N / (0.5 * self.p.beam))
        ts = 0.5 * (X - N / (0.5 * self.p.beam)) / self.p.c
        return torch.tensor([tp, ts], dtype=torch.float64).div(self.p.t_max).clamp(-1.0, 1.0)

    def _receive(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            kind = msg.get_type()
            if kind == "SET_MODE":
                self.mode = msg.custom_mode
                self.modes.append(msg.custom_mode)
            elif kind == "COMMAND_LONG":
                if msg.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = msg.param1 == 1
                self.conn.mav.command_ack_send(msg.command, 0)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                now = time.monotonic()
                if self.targets:
                    self.max_gap_s = max(self.max_gap_s, now - self.target_at)
                self.target = (msg.vx, msg.yaw_rate)
                self.target_at = now
                self.targets += 1

    def _send_telemetry(self, now_ms: int) -> None:
        x = self.x.tolist()
        psi, u, v, r = x[2], x[3], x[4], x[5]
        lat, lon = self.frame.to_latlon(x[0], x[1])
        vn, ve = u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi)
        self.conn.mav.global_position_int_send(
            now_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            0,
            0,
            round(vn * 100),
            round(ve * 100),
            0,
            round(math.degrees(psi) % 360.0 * 100) % 36000,
        )
        self.conn.mav.attitude_send(now_ms, 0.0, 0.0, psi, 0.0, 0.0, r)

    def run(self) -> None:
        t0 = time.monotonic()
        next_hb = next_tel = 0.0
        sub = round(self.step_s / TRUTH_DT)
        while not self.halt.is_set():
            now = time.monotonic() - t0
            self._receive()
            a = self._commands()
            with self.lock:
                for _ in range(sub):
                    self.x = rk4_step(self.veh, self.x, a, self.forcing, TRUTH_DT)
            if now >= next_hb:
                base = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                if self.armed:
                    base |= mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                self.conn.mav.heartbeat_send(
                    mavutil.mavlink.MAV_TYPE_SURFACE_BOAT,
                    mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    base,
                    self.mode,
                    mavutil.mavlink.MAV_STATE_ACTIVE,
                )
                next_hb = now + 1.0
            if now >= next_tel:
                self._send_telemetry(int(now * 1000))
                next_tel = now + 0.1
            time.sleep(max(0.0, t0 + now + self.step_s - time.monotonic()))

    def close(self) -> None:
        self.halt.set()
        self.join(timeout=5)
        self.conn.close()
