"""A process with a step kernel in its cache plans on it from the first plan, and says so: the
plan's timings and ``/readyz`` name how each platform's rollouts run."""

from __future__ import annotations

import shutil

from app.jobs.plan import run_plan
from tests.integration.service.conftest import ASV_MISSION, Api


def test_plans_run_on_the_cached_kernel_and_readyz_says_so(api: Api, kernel_cache, tmp_path):
    rt = api.rt
    shutil.copytree(kernel_cache, tmp_path / "kernels")
    rt.settings = rt.settings.model_copy(update={"data_dir": tmp_path, "kernels": True})
    models = api.client.get("/readyz").json()["checks"]["models"]
    assert models["status"] == "warming" and models["rollouts"] == {"asv": "eager", "auv": "eager"}
    rt.warm_up(("asv",))  # what serve and worker start in the background
    assert rt.kernel_status("asv") == "loaded" and rt.rollouts("asv") == "kernel"
    models = api.client.get("/readyz").json()["checks"]["models"]
    assert models["rollouts"] == {"asv": "kernel", "auv": "eager"}
    assert models["kernels"]["asv"] == "loaded" and models["status"] == "warming"  # auv eager
    h = api.h("operator")
    pid = api.client.post("/v1/missions", json=ASV_MISSION, headers=h).json()["id"]
    run_plan(rt, pid)
    doc = api.client.get(f"/v1/plans/{pid}", headers=h).json()
    assert doc["status"] == "succeeded"
    assert doc["timings"]["rollouts"] == "kernel" and doc["timings"]["compiled"] is False
