"""``wmplan vessel`` end to end: the service over real HTTP on loopback, the bridge, and an
ArduRover stand-in over MAVLink/UDP flying the truth simulator in real time."""

from __future__ import annotations

import math
import shutil
import socket
import threading
import time

import pytest
import uvicorn

from app.api import create_app
from app.jobs.plan import run_plan
from services.domain import Mission
from services.vessel.bridge import (
    EXIT_DONE,
    EXIT_SERVICE_LOST,
    ROVER_GUIDED,
    ROVER_HOLD,
    BridgeConfig,
    VesselBridge,
)
from tests.integration.service.conftest import ASV_MISSION, Api
from tests.integration.service.sim_rover import SimRover

MISSION = {
    **ASV_MISSION,
    "origin": {"lat": 58.97, "lon": 5.73},
    "goal": [6.0, 1.0],
    "options": {"use_llm": False, "budget": {"cd_rounds": 4, "adam_iters": 2}},
}


def _eventually(pred, timeout: float = 3.0) -> bool:
    """``pred()`` within ``timeout`` s (a UDP message is in flight for a moment)."""
    deadline = time.time() + timeout
    while not pred() and time.time() < deadline:
        time.sleep(0.05)
    return pred()


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Served:
    """The API on a loopback port, in a thread; ``kill`` stops answering at once."""

    def __init__(self, api: Api) -> None:
        port = _free_port()
        self.url = f"http://127.0.0.1:{port}"
        cfg = uvicorn.Config(create_app(api.rt), host="127.0.0.1", port=port, log_level="error")
        self.server = uvicorn.Server(cfg)
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        deadline = time.time() + 20
        while not self.server.started and time.time() < deadline:
            time.sleep(0.05)
        assert self.server.started

    def kill(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


@pytest.fixture
def flight(api: Api, kernel_cache, tmp_path):
    # a service as deployed: rollouts on the step kernel, replans in tens of ms; eager ones
    # take ~1 s here, and the vessel flies the next step's set point while it waits
    shutil.copytree(kernel_cache, tmp_path / "kernels")
    api.rt.settings = api.rt.settings.model_copy(update={"data_dir": tmp_path, "kernels": True})
    api.rt.warm_up(("asv",))
    assert api.rt.rollouts("asv") == "kernel"
    pid = api.client.post("/v1/missions", json=MISSION, headers=api.h("operator")).json()["id"]
    run_plan(api.rt, pid)
    plan = api.client.get(f"/v1/plans/{pid}", headers=api.h("viewer")).json()
    assert plan["status"] == "succeeded", plan
    served = Served(api)
    port = _free_port(socket.SOCK_DGRAM)
    mission = Mission.model_validate(
        {k: MISSION[k] for k in ("platform", "start", "goal", "boxes", "origin")}
    )
    sim = SimRover(port, mission)
    sim.start()
    cfg = BridgeConfig(
        mavlink=f"udpin:127.0.0.1:{port}", api=served.url, key=api.keys["vessel"], plan_id=pid
    )
    yield pid, plan, served, sim, cfg
    sim.close()
    served.kill()


def test_a_plan_flown_through_the_bridge_reaches_its_goal(flight) -> None:
    pid, plan, served, sim, cfg = flight
    logs: list[str] = []
    assert VesselBridge(cfg, log=logs.append).run() == EXIT_DONE, "\n".join(logs)
    end = sim.position
    # the bench measures how close (docs/results.md); here: it got there, in real time
    assert math.dist(end, MISSION["goal"]) < 1.5, "\n".join([str(end), *logs])
    assert sim.modes[0] == ROVER_GUIDED and _eventually(lambda: sim.mode == ROVER_HOLD)
    assert sim.targets > 10 and sim.max_gap_s < 3.0  # never long enough for the guided timeout
    replans = [line for line in logs if "replan after step" in line]
    assert replans and "mission complete" in logs[-1]


def test_a_killed_service_makes_the_vehicle_hold(flight) -> None:
    pid, plan, served, sim, cfg = flight
    logs: list[str] = []
    bridge = VesselBridge(cfg, log=logs.append)
    out: list[int] = []
    th = threading.Thread(target=lambda: out.append(bridge.run()))
    th.start()
    deadline = time.time() + 20
    while sim.targets == 0 and time.time() < deadline:  # it is flying the first step
        time.sleep(0.05)
    served.kill()
    th.join(timeout=sum(s["duration"] for s in plan["steps"]) + 30)
    assert out == [EXIT_SERVICE_LOST], logs
    assert _eventually(lambda: sim.mode == ROVER_HOLD) and sim.target == (0.0, 0.0)
    assert any("lost link to the service" in line for line in logs), logs
