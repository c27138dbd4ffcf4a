"""``wmplan vessel``: fly a plan on an ArduPilot vehicle over MAVLink, replanning as it goes.

Each step streams the macro's set point (:mod:`services.vessel.setpoints`) at ``setpoint_hz`` --
ArduRover drops a GUIDED target after 3 s without a new one (``Rover/mode_guided.cpp``), so
the stream, from a thread of its own that goes on while a replan is being answered, is what
keeps the boat moving -- and posts what the vehicle measured
(:mod:`services.vessel.mavlink_telemetry`) to ``POST /v1/plans/{id}/replan`` every ``report_s``
inside the step and at its end, flying the steps each answer gives. A lost link either way
(no HEARTBEAT for ``vehicle_timeout_s``; the service unreachable, timing out or answering
anything but 200) stops the vehicle: zero set points, then HOLD (ArduRover) or ALT_HOLD
(ArduSub, the depth hold), and says why.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

import httpx
from pymavlink import mavutil

from services.vessel.mavlink_telemetry import TelemetryMissingError, measurement
from services.vessel.setpoints import (
    MAV_FRAME_BODY_NED,
    STOP_ROVER,
    STOP_SUB,
    VELOCITY_YAW_RATE_MASK,
    RoverSetpoint,
    SubSticks,
    rover_setpoints,
    sub_sticks,
)

# ArduPilot custom modes (ArduRover / ArduSub mode numbers).
ROVER_GUIDED, ROVER_HOLD = 15, 4
SUB_MANUAL, SUB_ALT_HOLD = 19, 2
MSG_GLOBAL_POSITION_INT, MSG_ATTITUDE = 33, 30
MIN_STEP_LEFT_S = 0.5  # no report inside a step with less than this left of it
EXIT_DONE, EXIT_SERVICE_LOST, EXIT_VEHICLE_LOST, EXIT_REFUSED = 0, 2, 3, 4


class LinkLostError(RuntimeError):
    """The service or the vehicle stopped answering; ``code`` is the process exit code."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class BridgeConfig:
    mavlink: str  # pymavlink connection string: udpin:0.0.0.0:14550, tcp:host:5760, ...
    api: str  # the service's base URL
    key: str  # a vessel key for the plan's vehicle
    plan_id: str
    setpoint_hz: float = 4.0  # 12 set points inside ArduRover's 3 s guided timeout
    vehicle_timeout_s: float = 3.0  # ArduPilot's own GCS failsafe default is 5 s
    http_timeout_s: float = 10.0  # a replan takes well under 1 s on a warm service
    telemetry_hz: float = 10.0
    report_s: float = 2.0  # a report inside a step this often (the service re-times it)


class VesselBridge:
    """One plan on one vehicle. A streaming thread owns the link's rhythm: it sends the current
    set point every ``1 / setpoint_hz`` s and reads every message, so the stream goes on while
    the main thread waits for a replan (ArduRover would stop after 3 s of silence); all
    connection I/O holds ``io``."""

    def __init__(self, cfg: BridgeConfig, log: Callable[[str], None] = print) -> None:
        self.cfg, self.log = cfg, log
        self.latest: dict[str, object] = {}
        self.last_heartbeat = 0.0
        self.platform = "asv"
        self.seq = 0
        self.conn = None
        self.target = (1, 1)
        self.io = threading.Lock()
        self.current: RoverSetpoint | SubSticks | None = None  # None: not streaming
        self.lost: str | None = None  # why the vehicle link was lost
        self.halt = threading.Event()
        self.streamer: threading.Thread | None = None

    # -- the vehicle ------------------------------------------------------------------------
    def _pump(self) -> None:
        """Read every message waiting (holding ``io``); note a silent vehicle."""
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcSystem() == self.target[0]:
                self.last_heartbeat = time.monotonic()
            self.latest[kind] = msg
        if time.monotonic() - self.last_heartbeat > self.cfg.vehicle_timeout_s:
            self.lost = (
                f"lost link to the vehicle: no HEARTBEAT for {self.cfg.vehicle_timeout_s:.0f} s"
            )

    def _stream_loop(self) -> None:
        period = 1.0 / self.cfg.setpoint_hz
        next_send = 0.0
        while not self.halt.is_set():
            with self.io:
                self._pump()
                now = time.monotonic()
                if self.current is not None and now >= next_send:
                    self._send(self.current)
                    next_send = now + period
            time.sleep(0.01)

    def _send(self, sp: RoverSetpoint | SubSticks) -> None:
        sysid, comp = self.target
        if isinstance(sp, RoverSetpoint):
            ms = int(time.monotonic() * 1000) & 0xFFFFFFFF
            frame, mask = MAV_FRAME_BODY_NED, VELOCITY_YAW_RATE_MASK
            pos, acc = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            self.conn.mav.set_position_target_local_ned_send(
                ms, sysid, comp, frame, mask, *pos, sp.vx, sp.vy, 0.0, *acc, 0.0, sp.yaw_rate
            )
        else:
            self.conn.mav.manual_control_send(sysid, sp.x, sp.y, sp.z, sp.r, 0)

    def _stop_setpoint(self) -> RoverSetpoint | SubSticks:
        return STOP_ROVER if self.platform == "asv" else STOP_SUB

    def _setpoint(self, macro: str) -> RoverSetpoint | SubSticks:
        return (rover_setpoints() if self.platform == "asv" else sub_sticks())[macro]

    def _mode(self, mode: int) -> None:
        with self.io:
            self.conn.mav.set_mode_send(
                self.target[0], mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode
            )

    def _command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        with self.io:
            self.conn.mav.command_long_send(*self.target, command, 0, *p)

    def stop(self, why: str) -> None:
        """End the stream, send zero set points, then the hold mode; never raises (it runs on
        the way out)."""
        self.halt.set()
        if self.streamer is not None:
            self.streamer.join(timeout=2)
        if self.conn is None:
            self.log(f"[vessel] stopped before connecting to the vehicle: {why}")
            return
        try:
            with self.io:
                for _ in range(3):
                    self._send(self._stop_setpoint())
            self._mode(ROVER_HOLD if self.platform == "asv" else SUB_ALT_HOLD)
        except Exception as exc:  # the link may be what failed
            why = f"{why} (and the stop could not be sent: {exc})"
        self.log(f"[vessel] holding: {why}")

    def _fly(self, sp: RoverSetpoint | SubSticks, until: float) -> None:
        """Stream ``sp`` until ``until`` (monotonic s); a lost vehicle ends the flight."""
        self.current = sp
        while time.monotonic() < until:
            if self.lost:
                raise LinkLostError(self.lost, EXIT_VEHICLE_LOST)
            time.sleep(0.01)

    # -- the service ------------------------------------------------------------------------
    def _http(self, http: httpx.Client, method: str, url: str, **kw) -> dict:
        try:
            r = http.request(method, url, **kw)
        except httpx.HTTPError as exc:
            raise LinkLostError(
                f"lost link to the service: {type(exc).__name__}", EXIT_SERVICE_LOST
            ) from None
        if r.status_code >= 500:
            raise LinkLostError(f"the service failed: HTTP {r.status_code}", EXIT_SERVICE_LOST)
        if r.status_code != 200:
            detail = r.json().get("detail", r.text) if r.content else ""
            raise LinkLostError(
                f"the service refused: HTTP {r.status_code}: {detail}", EXIT_REFUSED
            )
        return r.json()

    def _report(self, http: httpx.Client, step: int, elapsed_s: float | None = None) -> dict:
        if self.lost:
            raise LinkLostError(self.lost, EXIT_VEHICLE_LOST)
        with self.io:
            latest = dict(self.latest)
        try:
            m = measurement(latest, self.platform)
        except TelemetryMissingError as exc:
            raise LinkLostError(str(exc), EXIT_VEHICLE_LOST) from None
        self.seq += 1
        body = {
            "step_index": step,
            **({} if elapsed_s is None else {"elapsed_s": round(elapsed_s, 3)}),
            "seq": self.seq,
            "timestamp": datetime.now(UTC).isoformat(),
            "measurement": m,
        }
        return self._http(http, "POST", f"/v1/plans/{self.cfg.plan_id}/replan", json=body)

    # -- the mission ------------------------------------------------------------------------
    def _connect(self) -> None:
        self.conn = mavutil.mavlink_connection(self.cfg.mavlink, source_system=255)
        hb = self.conn.wait_heartbeat(timeout=10)
        if hb is None:
            raise LinkLostError("no HEARTBEAT from the vehicle in 10 s", EXIT_VEHICLE_LOST)
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())
        self.last_heartbeat = time.monotonic()
        interval_us = 1e6 / self.cfg.telemetry_hz
        for msg_id in (MSG_GLOBAL_POSITION_INT, MSG_ATTITUDE):
            self._command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        self.streamer = threading.Thread(target=self._stream_loop, daemon=True)
        self.streamer.start()

    def _fly_step(
        self, http: httpx.Client, k: int, steps: list[tuple[str, float]], start: float
    ) -> tuple[bool, float]:
        """Fly step ``k`` of ``steps`` (updated in place from each answer), begun at ``start``
        (monotonic s), reporting every ``report_s`` inside it (the service re-times the rest
        of the step: the last leg ends at the goal, not where the model thought the step
        would end) and at its end. Returns whether the service says the goal is reached, and
        when the next step began: its set point goes out before the end report, since the
        service counts the next step from the report on, not from its answer."""
        macro, seconds = steps[k]
        sp = self._setpoint(macro)
        self.log(f"[vessel] step {k}: {macro} for {seconds:.1f} s")
        end = start + seconds
        while True:
            report_at = time.monotonic() + self.cfg.report_s
            mid = report_at < end - MIN_STEP_LEFT_S
            self._fly(sp, report_at if mid else end)
            elapsed = time.monotonic() - start
            next_start = time.monotonic()
            if not mid:
                nxt = next((m for m, d in steps[k + 1 :] if d > 0), None)
                self.current = self._setpoint(nxt) if nxt else self._stop_setpoint()
            d = self._report(http, k, elapsed if mid else None)
            rest = [(s["macro"], s["duration"]) for s in d["remaining_steps"]]
            # the service counts a report within its clock's rounding of the end as the end
            mid = mid and len(rest) == len(steps) - k
            if mid:  # the answer's first step is the rest of this one
                steps[k:] = [(macro, elapsed + rest[0][1]), *rest[1:]]
                end = start + steps[k][1]
            else:
                steps[k + 1 :] = rest
            self.log(
                f"[vessel] replan {'in' if mid else 'after'} step {k} at {elapsed:.1f} s: "
                f"{d['reason']}; {d['measured_d_goal_m']:.2f} m from the goal"
            )
            if d["goal_reached"] or not mid:
                return d["goal_reached"], next_start

    def run(self) -> int:
        """Fly the plan; the exit code says how it ended (``EXIT_*``)."""
        cfg = self.cfg
        headers = {"Authorization": f"Bearer {cfg.key}"}
        with httpx.Client(base_url=cfg.api, headers=headers, timeout=cfg.http_timeout_s) as http:
            try:
                plan = self._http(http, "GET", f"/v1/plans/{cfg.plan_id}")
                if plan["status"] != "succeeded":
                    raise LinkLostError(f"plan is {plan['status']}, not ready to fly", EXIT_REFUSED)
                self.platform = plan["platform"]
                steps = [(s["macro"], s["duration"]) for s in plan["steps"]]
                self._connect()
                self._mode(ROVER_GUIDED if self.platform == "asv" else SUB_MANUAL)
                self._command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                k, start = 0, time.monotonic()
                while k < len(steps):
                    if steps[k][1] > 0:
                        reached, start = self._fly_step(http, k, steps, start)
                        if reached:
                            break
                    k += 1
            except LinkLostError as exc:
                self.stop(str(exc))
                return exc.code
            except KeyboardInterrupt:
                self.stop("interrupted")
                return EXIT_REFUSED
        self.stop("mission complete")
        return EXIT_DONE
