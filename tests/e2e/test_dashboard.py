"""The ops dashboard driven in a real browser: Debian's Chromium under Playwright, against
``wmplan serve`` (embedded PostgreSQL, in-process worker) and an Ollama stand-in. Each test
saves screenshots under its output folder and fails on any JavaScript error or console error
(a CSP violation among them)."""

from __future__ import annotations

import json
import re
import shutil
import time
from datetime import UTC, datetime
from pathlib import Path

import pytest
from playwright import sync_api as playwright

from app.soak.cluster import Service
from app.soak.ollama_stub import OllamaStub
from tests.conftest import stop_embedded
from tests.integration.service.conftest import slalom_chart_upload
from tests.tile_server import TileServer

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
SKELETON = json.dumps(
    {"steps": [{"macro": "turn_left", "duration": 0.4}, {"macro": "move_forward", "duration": 6.0}]}
)
QUICK = {"use_llm": True, "budget": {"cd_rounds": 3, "adam_iters": 2}}


def mission(name: str, options: dict = QUICK) -> dict:
    return {
        "platform": "asv",
        "vehicle_id": "bb1",
        "name": name,
        "start": [0.0, 0.0, 0.0],
        "goal": [6.0, 1.5],
        "boxes": [
            {"center": [3.0, -1.5], "half": [0.6, 0.6], "label": "buoy"},
            {"center": [3.5, 3.0], "half": [0.5, 0.8], "label": "tower"},
        ],
        "options": options,
    }


@pytest.fixture(scope="module")
def ollama():
    with OllamaStub() as stub:
        yield stub


@pytest.fixture(scope="module")
def tiles():
    t = TileServer()
    yield t
    t.close()


@pytest.fixture(scope="module")
def svc(tmp_path_factory, ollama: OllamaStub, tiles: TileServer):
    tmp = tmp_path_factory.mktemp("dash")
    env = {
        "WMPLAN_OLLAMA_HOST": ollama.url,
        "WMPLAN_COMPILE": "0",
        "WMPLAN_HEARTBEAT_S": "1",
        "WMPLAN_UI_TILE_URL": tiles.url + "/{z}/{y}/{x}.png",
    }
    service = Service(tmp, env)
    yield service
    service.close()
    stop_embedded(tmp / "var" / "postgres")


def key(svc: Service, role: str, vehicle: str | None = None) -> str:
    args = ["keys", "create", "--role", role, "--json"]
    args += ["--vehicle", vehicle] if vehicle else []
    return json.loads(svc.cli(*args))["key"]


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).exists():
        pytest.fail("no Chromium: install Debian's chromium package (`.ci/run` does)")
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=CHROMIUM,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        yield b
        b.close()


@pytest.fixture
def page(browser, request, tmp_path: Path):
    """A fresh browser context; JavaScript and console errors fail the test."""
    ctx = browser.new_context(viewport={"width": 1400, "height": 900})
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    pg.on(
        "console",
        lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None,
    )
    pg.errors = errors
    pg.expected_status = {401, 403, 404}  # answers a test provokes on purpose
    pg.shots = tmp_path
    yield pg
    pg.screenshot(path=str(tmp_path / "last.png"), full_page=True)
    ctx.close()
    # Chromium logs every non-2xx answer as a failed load; those the test provoked are expected
    provoked = tuple(f"the server responded with a status of {c}" for c in pg.expected_status)
    bad = [e for e in errors if not any(p in e for p in provoked)]
    assert not bad, bad


def sign_in(pg, svc: Service, api_key: str) -> None:
    pg.goto(svc.url + "/")
    assert pg.url.endswith("/ui/")
    pg.get_by_test_id("api-key").fill(api_key)
    pg.get_by_test_id("api-key").press("Enter")
    pg.get_by_test_id("who").wait_for(state="visible")


def view(pg):
    """The plan view (the list's rows stay in the page, hidden, beside it)."""
    return pg.get_by_test_id("plan-view")


def now() -> str:
    return datetime.now(UTC).isoformat()


def test_a_plan_appears_succeeds_and_its_track_grows(page, svc: Service, ollama) -> None:
    ollama.answers = [SKELETON]
    sign_in(page, svc, svc.key)
    pid = svc.http.post("/v1/missions", json=mission("dash-leg")).json()["id"]
    row = page.locator(f'[data-testid=plan-row][data-plan-id="{pid}"]')
    row.wait_for(timeout=10_000)  # the list updates without a reload
    status = row.get_by_test_id("plan-status")
    playwright.expect(status).to_have_text("succeeded", timeout=180_000)
    page.screenshot(path=str(page.shots / "plans.png"), full_page=True)

    row.click()
    playwright.expect(view(page).get_by_test_id("plan-status")).to_have_text("succeeded")
    page.get_by_test_id("predicted-path").wait_for()
    assert page.locator("#plan-view [data-testid=boxes] path").count() == 2
    assert page.get_by_test_id("start").count() == page.get_by_test_id("goal").count() == 1
    playwright.expect(page.get_by_test_id("fact-LLM")).to_contain_text("ok")
    assert page.locator("#phases svg text").count() >= 2  # each phase's name and best J

    vessel = {"Authorization": f"Bearer {key(svc, 'vessel', 'bb1')}"}
    plan = svc.http.get(f"/v1/plans/{pid}").json()
    state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    for i in range(len(plan["steps"])):
        state = [state[0] + 2.0, state[1] + 0.5, *state[2:]]
        rep = {"step_index": i, "seq": i + 1, "timestamp": now(), "state": state}
        r = svc.http.post(f"/v1/plans/{pid}/replan", json=rep, headers=vessel)
        assert r.status_code == 200, r.text
        track = page.get_by_test_id("executed-track")
        playwright.expect(track).to_have_attribute("data-points", str(i + 2), timeout=10_000)
        playwright.expect(page.get_by_test_id("replan-row")).to_have_count(i + 1)
        if r.json()["goal_reached"]:  # the execution is over; later steps are skipped
            break
    page.get_by_test_id("vehicle-pose").wait_for()
    playwright.expect(page.get_by_test_id("stream-state")).to_have_text("execution over")
    page.screenshot(path=str(page.shots / "plan.png"), full_page=True)


def test_a_mission_with_an_origin_is_drawn_on_the_basemap(page, svc: Service, tiles) -> None:
    m = {**mission("dash-geo"), "origin": {"lat": 57.0, "lon": 7.0}, "options": {"use_llm": False}}
    m["boxes"][0]["label"] = '<img id="injected" src="x">buoy'  # text, never markup
    m["options"]["budget"] = QUICK["budget"]
    pid = svc.http.post("/v1/missions", json=m).json()["id"]
    sign_in(page, svc, svc.key)
    page.goto(f"{svc.url}/ui/#/plans/{pid}")
    playwright.expect(view(page).get_by_test_id("plan-status")).to_have_text(
        "succeeded", timeout=180_000
    )
    page.get_by_test_id("predicted-path").wait_for()
    assert page.locator("[data-testid=boxes] path").count() == 2
    playwright.expect(page.locator("img.leaflet-tile-loaded").first).to_be_visible()
    assert tiles.requests and all(r["path"].endswith(".png") for r in tiles.requests)
    page.locator("#plan-view [data-testid=boxes] path").first.hover()
    playwright.expect(page.locator(".leaflet-tooltip")).to_have_text(m["boxes"][0]["label"])
    assert page.locator("#injected").count() == 0
    # the boxes lie where the server's geodesy puts them: north of the origin, 57.0000x deg
    corners = svc.http.get(f"/v1/plans/{pid}/mission").json()["wgs84"]["boxes"][0]
    assert all(57.0 < c[0] < 57.001 and 6.999 < c[1] < 7.001 for c in corners)


def test_a_map_shows_its_raster_cells_and_boxes(page, svc: Service) -> None:
    upload = slalom_chart_upload(classifier="chart")  # the stub LLM is no VLM
    map_id = svc.http.post("/v1/maps", json=upload).json()["id"]
    deadline = time.time() + 180
    while (doc := svc.http.get(f"/v1/maps/{map_id}").json())["status"] not in (
        "succeeded",
        "failed",
    ):
        assert time.time() < deadline, doc
        time.sleep(0.5)
    assert doc["status"] == "succeeded", doc
    cells = svc.http.get(f"/v1/maps/{map_id}/cells").json()["cells"]
    sign_in(page, svc, svc.key)
    page.goto(f"{svc.url}/ui/#/maps/{map_id}")
    playwright.expect(page.get_by_test_id("map-cells-drawn")).to_contain_text(str(len(cells)))
    raster = page.get_by_test_id("map-raster")
    playwright.expect(raster).to_have_attribute("src", re.compile("^blob:"))
    assert page.evaluate("document.querySelector('[data-testid=map-raster]').naturalWidth") > 0
    assert page.locator("#maps-view [data-testid=boxes] path").count() == len(doc["boxes"])
    playwright.expect(page.get_by_test_id("map-forecast")).to_have_text("scenario")
    page.screenshot(path=str(page.shots / "map.png"), full_page=True)
    page.goto(f"{svc.url}/ui/#/maps")  # the list, newest first
    playwright.expect(
        page.locator(f'[data-testid=map-row][data-map-id="{map_id}"]')
    ).to_be_visible()


def test_a_dropped_event_stream_reconnects_and_says_so(page, svc: Service, ollama) -> None:
    ollama.answers = [SKELETON]
    pid = svc.http.post("/v1/missions", json=mission("dash-stream")).json()["id"]
    deadline = time.time() + 180
    while svc.http.get(f"/v1/plans/{pid}").json()["status"] != "succeeded":
        assert time.time() < deadline
        time.sleep(0.5)
    refused = []

    def drop(route) -> None:  # the stream's first two tries fail, as behind a flaky link
        if len(refused) < 2:
            refused.append(route.request.url)
            route.fulfill(status=503, body="")
        else:
            route.continue_()

    page.route("**/events?follow=true", drop)
    page.expected_status.add(503)
    sign_in(page, svc, svc.key)
    page.goto(f"{svc.url}/ui/#/plans/{pid}")
    state = page.get_by_test_id("stream-state")
    playwright.expect(state).to_contain_text("reconnecting in 2 s", timeout=10_000)
    playwright.expect(state).to_have_text("live", timeout=10_000)
    playwright.expect(view(page).get_by_test_id("plan-status")).to_have_text("succeeded")
    assert len(refused) == 2


def test_an_operator_cancels_a_queued_plan_a_viewer_cannot(page, svc: Service, ollama) -> None:
    # The first plan holds the one worker while the second is looked at: its LLM answers after
    # 8 s (within the deadline), whatever this machine's speed makes of its optimization.
    ollama.answers = [("sleep", 8), SKELETON]
    slow = {"use_llm": True, "budget": {"cd_rounds": 12, "adam_iters": 6}}
    first = svc.http.post("/v1/missions", json=mission("dash-slow", slow)).json()["id"]
    queued = svc.http.post("/v1/missions", json=mission("dash-queued")).json()["id"]

    viewer = page.context.browser.new_context().new_page()
    sign_in(viewer, svc, key(svc, "viewer"))
    viewer.goto(f"{svc.url}/ui/#/plans/{queued}")
    playwright.expect(view(viewer).get_by_test_id("plan-status")).to_have_text("queued")
    assert viewer.get_by_test_id("cancel").is_hidden()
    viewer.context.close()

    sign_in(page, svc, svc.key)
    page.goto(f"{svc.url}/ui/#/plans/{queued}")
    playwright.expect(view(page).get_by_test_id("plan-status")).to_have_text("queued")
    page.get_by_test_id("cancel").click()
    playwright.expect(view(page).get_by_test_id("plan-status")).to_have_text("cancelled")
    assert svc.http.get(f"/v1/plans/{queued}").json()["status"] == "cancelled"
    page.get_by_role("link", name="← plans").click()  # back to the list, then another plan
    page.locator(f'[data-testid=plan-row][data-plan-id="{first}"]').click()
    playwright.expect(view(page).get_by_test_id("plan-title")).to_contain_text(first)
    playwright.expect(view(page).get_by_test_id("plan-status")).not_to_have_text("cancelled")
    svc.http.post(f"/v1/plans/{first}/cancel")


def test_a_refused_key_and_a_down_llm_are_said_plainly(page, svc: Service, ollama) -> None:
    page.goto(svc.url + "/ui/")
    page.get_by_test_id("api-key").fill("wmp_not-a-key")
    page.get_by_test_id("api-key").press("Enter")
    playwright.expect(page.get_by_test_id("message")).to_contain_text("401")
    assert page.get_by_test_id("who").is_hidden()
    assert page.evaluate("sessionStorage.getItem('wmplan.apiKey')") is None

    playwright.expect(page.get_by_test_id("health-llm")).to_have_class("chip ok", timeout=15_000)
    ollama.close()  # the LLM goes down
    playwright.expect(page.get_by_test_id("health-llm")).to_have_class("chip down", timeout=15_000)
    playwright.expect(page.get_by_test_id("health-database")).to_have_class("chip ok")


def test_the_page_is_served_with_a_strict_content_security_policy(svc: Service) -> None:
    r = svc.http.get("/ui/")
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "unsafe-inline" not in csp
    assert "frame-ancestors 'none'" in csp
    assert "access-control-allow-origin" not in r.headers
    assert svc.http.get("/ui/../app/api.py").status_code == 404
    assert svc.http.get("/ui/%2e%2e/api.py").status_code == 404


def test_two_hundred_plans_list_and_page(page, svc: Service) -> None:
    from app.db import Database, Plan

    db = Database(svc.database_url)
    with db.session() as s:
        for i in range(200):
            s.add(
                Plan(
                    status="succeeded" if i % 3 else "failed",
                    platform="asv",
                    vehicle_id=f"bb{i % 4}",
                    planner="gradient",
                    mission=mission(f"bulk-{i}"),
                    attempts=1,
                    version=1,
                )
            )
    db.dispose()
    t0 = time.perf_counter()
    sign_in(page, svc, svc.key)
    playwright.expect(page.get_by_test_id("plan-row")).to_have_count(100)
    took = time.perf_counter() - t0
    page.screenshot(path=str(page.shots / "plans.png"))
    print(f"\n200 plans in the database: signed in, first 100 rows shown in {took:.2f} s")
    page.get_by_test_id("page-older").click()
    playwright.expect(page.get_by_test_id("list-info")).to_contain_text("plans 101-")
    page.get_by_test_id("filter-status").select_option("failed")
    playwright.expect(page.get_by_test_id("list-info")).to_contain_text("plans 1-")
    statuses = page.get_by_test_id("plans-table").get_by_test_id("plan-status").all_inner_texts()
    assert statuses and set(statuses) == {"failed"}
