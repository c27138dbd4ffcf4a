"""An in-process API (FastAPI TestClient) on a fresh migrated database, with one key per role."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from app.api import create_app
from app.auth import create_key
from app.db import Database
from app.migrate import upgrade
from app.runtime import Runtime
from app.settings import Settings

ASV_MISSION = {
    "platform": "asv",
    "vehicle_id": "bb1",
    "name": "short-leg",
    "start": [0.0, 0.0, 0.0],
    "goal": [5.0, 1.0],
    "boxes": [{"center": [2.5, -2.0], "half": [0.5, 0.5], "label": "buoy"}],
    "options": {"use_llm": False, "budget": {"cd_rounds": 2, "adam_iters": 1}},
}


def worker_heartbeat(rt: Runtime) -> None:
    """A live worker's heartbeat row, as Procrastinate writes it (readiness counts these)."""
    with rt.db.engine.begin() as conn:
        conn.execute(text("INSERT INTO procrastinate_workers DEFAULT VALUES"))


@dataclass
class Api:
    client: TestClient
    rt: Runtime
    keys: dict[str, str]

    def h(self, role: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.keys[role]}"}


@pytest.fixture
def api(db_url: str) -> Api:
    upgrade(db_url)
    st = Settings(
        database_url=db_url,
        ollama_host="http://127.0.0.1:9",
        compile=False,
        rate_limit_per_s=1000.0,
        rate_limit_burst=1000,
        anon_rate_limit_per_s=1000.0,
        anon_rate_limit_burst=1000,
    )
    rt = Runtime(st, Database(db_url))
    keys = {
        r: create_key(rt.db, r, "bb1" if r == "vessel" else None)[1]
        for r in ("operator", "viewer", "vessel")
    }
    keys["other_vessel"] = create_key(rt.db, "vessel", "bb2")[1]
    with TestClient(create_app(rt)) as client:
        yield Api(client, rt, keys)
    rt.db.dispose()


def slalom_chart_upload(classifier: str = "auto") -> dict:
    """A ``POST /v1/maps`` body: the slalom scene rendered as a chart, with its route."""
    import base64

    from services.mapping.evaluation import png_bytes
    from services.mapping.render import render, scene_for
    from services.scenarios import load_mission

    m = load_mission("asv", "slalom")
    r = render(scene_for(m), seed=9)
    return {
        "name": "slalom chart",
        "image_base64": base64.b64encode(png_bytes(r)).decode(),
        "georef": r.georef.model_dump(exclude_none=True),
        "start": m.start,
        "goal": m.goal,
        "classifier": classifier,
        "environment": m.environment.model_dump(),
    }
