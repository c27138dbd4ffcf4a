// wmplan ops dashboard. Plain browser JavaScript (no build step), Leaflet for the map.
// The API key lives in sessionStorage and goes out as the X-API-Key header only; the page
// never writes HTML from data (textContent everywhere), so nothing a mission carries can run.
"use strict";

(() => {
  const KEY_STORE = "wmplan.apiKey";
  const PAGE_SIZE = 100; // the API's largest page
  const LIST_POLL_MS = 3000;
  const HEALTH_POLL_MS = 5000;
  const MAX_BACKOFF_MS = 15000;
  const $ = (id) => document.getElementById(id);

  const st = {
    key: sessionStorage.getItem(KEY_STORE),
    role: null,
    config: { tile_url: null, tile_attribution: "" },
    cursors: [null], // cursor of each page seen; the last is the current page's
    listTag: null,
    listTimer: null,
    plan: null, // the open plan's view state
  };

  class HttpError extends Error {
    constructor(status, detail) {
      super(detail);
      this.status = status;
    }
  }

  // ---- small DOM helpers -------------------------------------------------------------------
  function el(tag, attrs = {}, ...kids) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (k === "class") e.className = v;
      else if (k === "text") e.textContent = v;
      else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
      else e.setAttribute(k, v);
    }
    for (const kid of kids) e.append(kid);
    return e;
  }
  const tip = (text) => el("span", { text }); // Leaflet writes a string tooltip as HTML
  const fmtTime = (iso) => (iso ? new Date(iso).toLocaleString() : "");
  const fmtNum = (x, d = 2) => (x === null || x === undefined ? "" : Number(x).toFixed(d));

  function show(message, kind = "error") {
    const m = $("message");
    m.textContent = message;
    m.className = "message" + (kind === "info" ? " info" : "");
  }
  const clearMessage = () => $("message").classList.add("hidden");

  // ---- the API -------------------------------------------------------------------------------
  async function api(path, opts = {}) {
    const headers = { "X-API-Key": st.key || "", ...(opts.headers || {}) };
    const r = await fetch(path, { ...opts, headers });
    if (r.ok || r.status === 304) return r;
    let detail = r.statusText;
    try {
      detail = (await r.json()).detail || detail;
    } catch (_) {
      /* not a problem document */
    }
    if (r.status === 401) {
      signOut();
      show("The API key was refused (401): " + detail + ". Paste a valid key.");
    } else if (r.status === 403) {
      show("This key may not do that (403): " + detail);
    }
    throw new HttpError(r.status, detail);
  }

  // ---- sign-in -------------------------------------------------------------------------------
  async function signIn(key) {
    st.key = key;
    try {
      const me = await (await api("/v1/me")).json();
      sessionStorage.setItem(KEY_STORE, key);
      st.role = me.role;
      $("who-role").textContent = me.role + (me.vehicle_id ? " (" + me.vehicle_id + ")" : "");
      $("signin").classList.add("hidden");
      $("who").classList.remove("hidden");
      clearMessage();
      route();
    } catch (e) {
      if (!(e instanceof HttpError)) show("Cannot reach the service: " + e.message);
    }
  }

  function signOut() {
    sessionStorage.removeItem(KEY_STORE);
    st.key = null;
    st.role = null;
    $("signin").classList.remove("hidden");
    $("who").classList.add("hidden");
    leaveViews();
    for (const v of document.querySelectorAll(".view")) v.classList.add("hidden");
  }

  // ---- health strip (GET /readyz needs no key) ---------------------------------------------
  const HEALTH = ["database", "queue", "workers", "models", "graph", "llm"];
  async function pollHealth() {
    const box = $("health");
    try {
      const doc = await (await fetch("/readyz")).json();
      box.replaceChildren(
        ...HEALTH.filter((k) => doc.checks[k]).map((k) => {
          const c = doc.checks[k];
          const cls = c.status === "ok" ? "ok" : c.status === "down" || c.status === "unavailable" ? "down" : "warn";
          const label = k === "queue" && c.status === "ok" ? `queue ${c.waiting} waiting` : `${k} ${c.status}`;
          const chip = el("span", { class: "chip " + cls, "data-testid": "health-" + k, text: label });
          chip.title = c.effect || c.error || "";
          return chip;
        }),
      );
    } catch (e) {
      box.replaceChildren(el("span", { class: "chip down", "data-testid": "health-service", text: "service unreachable" }));
    }
  }

  // ---- plans list ------------------------------------------------------------------------------
  function listQuery() {
    const q = new URLSearchParams({ limit: String(PAGE_SIZE) });
    for (const [name, id] of [["status", "f-status"], ["platform", "f-platform"], ["vehicle", "f-vehicle"]]) {
      const v = $(id).value.trim();
      if (v) q.set(name, v);
    }
    const cur = st.cursors[st.cursors.length - 1];
    if (cur) q.set("cursor", cur);
    return "/v1/plans?" + q;
  }

  async function loadList() {
    clearTimeout(st.listTimer);
    try {
      const r = await api(listQuery(), { headers: st.listTag ? { "If-None-Match": st.listTag } : {} });
      if (r.status !== 304) {
        st.listTag = r.headers.get("ETag");
        renderList(await r.json());
      }
    } catch (e) {
      if (e.status === 422) show("Filter refused: " + e.message);
      else if (!(e instanceof HttpError)) show("Cannot reach the service: " + e.message);
      if (e.status === 401) return;
    }
    st.listTimer = setTimeout(loadList, LIST_POLL_MS);
  }

  function renderList(page) {
    const rows = page.items.map((p) =>
      el(
        "tr",
        { class: "plan-row", "data-testid": "plan-row", "data-plan-id": p.id, onclick: () => (location.hash = "#/plans/" + p.id) },
        el("td", { class: "status " + p.status, "data-testid": "plan-status", text: p.status }),
        el("td", { text: p.platform }),
        el("td", { text: p.vehicle_id }),
        el("td", { text: p.planner }),
        el("td", { text: p.name }),
        el("td", { text: fmtTime(p.created_at) }),
        el("td", { text: fmtTime(p.finished_at) }),
        el("td", { text: p.plan_time_s === null ? "" : fmtNum(p.plan_time_s, 1) + " s" }),
      ),
    );
    $("plans-body").replaceChildren(...rows);
    st.nextCursor = page.next_cursor;
    $("page-older").disabled = !page.next_cursor;
    $("page-newest").disabled = st.cursors.length === 1;
    const first = (st.cursors.length - 1) * PAGE_SIZE;
    $("list-info").textContent = rows.length
      ? `plans ${first + 1}-${first + rows.length}${page.next_cursor ? " (older on the next page)" : ""}`
      : "no plans";
  }

  function resetList() {
    st.cursors = [null];
    st.listTag = null;
    loadList();
  }

  // ---- plan view -------------------------------------------------------------------------------
  function newMap(id, geo) {
    const opts = geo ? { zoomSnap: 0.25, maxZoom: 22 } : { crs: L.CRS.Simple, minZoom: -4, maxZoom: 6, zoomSnap: 0.25 };
    const map = L.map(id, { ...opts, attributionControl: Boolean(geo) });
    const pane = map.createPane("boxes");
    pane.setAttribute("data-testid", "boxes");
    if (geo) L.tileLayer(st.config.tile_url, { attribution: st.config.tile_attribution, maxZoom: 22, maxNativeZoom: 19 }).addTo(map);
    return map;
  }

  function tagged(layer, testid) {
    const e = layer.getElement && layer.getElement();
    if (e) e.setAttribute("data-testid", testid);
    return layer;
  }

  async function openPlan(id) {
    const view = { id, reports: [], lastSeq: -1, abort: new AbortController(), doc: null };
    st.plan = view;
    $("plan-title").textContent = id;
    for (const t of ["steps-body", "replan-log", "phases", "plan-facts"]) $(t).replaceChildren();
    try {
      const mission = await (await api(`/v1/plans/${id}/mission`)).json();
      if (st.plan !== view) return;
      view.mission = mission;
      view.geo = Boolean(mission.wgs84 && st.config.tile_url);
      // NED metres [north, east] on a plain CRS (lat = north, lng = east), or WGS84 on tiles
      view.ll = (ned, wgs) => (view.geo ? [wgs[0], wgs[1]] : [ned[0], ned[1]]);
      drawMission(view);
    } catch (e) {
      if (e.status === 404) show("No such plan (404): " + id);
      return;
    }
    follow(view);
  }

  function drawMission(view) {
    const m = view.mission;
    if (view.map) view.map.remove();
    view.map = newMap("map", view.geo);
    const w = m.wgs84 || {};
    const corners = m.boxes.map((b, i) => {
      const [n, e] = b.center;
      const [hn, he] = b.half;
      return view.geo ? w.boxes[i] : [[n - hn, e - he], [n - hn, e + he], [n + hn, e + he], [n + hn, e - he]];
    });
    const start = view.ll(m.start, w.start || []);
    const goal = view.ll(m.goal, w.goal || []);
    // the view first: Leaflet adds layers (and their elements) once the map has one
    view.map.fitBounds(L.latLngBounds([start, goal, ...corners.flat()]).pad(0.25));
    m.boxes.forEach((b, i) => {
      const poly = L.polygon(corners[i], { pane: "boxes", color: "#c62828", weight: 1, fillOpacity: 0.35 });
      poly.bindTooltip(tip(b.label || "obstacle")).addTo(view.map);
    });
    tagged(L.circleMarker(start, { radius: 6, color: "#1565c0" }).bindTooltip("start").addTo(view.map), "start");
    tagged(L.circleMarker(goal, { radius: 6, color: "#2e7d32" }).bindTooltip("goal").addTo(view.map), "goal");
    view.layers = {};
  }

  function drawPlan(view) {
    const p = view.doc;
    const map = view.map;
    const path = view.geo ? p.predicted_path_wgs84 : p.predicted_path;
    if (path && path.length && !view.layers.predicted) {
      view.layers.predicted = tagged(
        L.polyline(path.map((q) => [q[0], q[1]]), { color: "#1565c0", weight: 2, dashArray: "6 4" }).addTo(map),
        "predicted-path",
      );
    }
    const track = [view.ll(view.mission.start, (view.mission.wgs84 || {}).start || [])];
    for (const r of view.reports) track.push(view.ll(r.position, r.position_wgs84 || []));
    if (view.reports.length) {
      if (view.layers.executed) view.layers.executed.setLatLngs(track);
      else view.layers.executed = tagged(L.polyline(track, { color: "#ef6c00", weight: 3 }).addTo(map), "executed-track");
      view.layers.executed.getElement().setAttribute("data-points", String(track.length));
      const last = view.reports[view.reports.length - 1];
      const at = track[track.length - 1];
      if (view.layers.pose) view.layers.pose.remove();
      view.layers.pose = tagged(
        L.circleMarker(at, { radius: 7, color: "#ef6c00", fillOpacity: 0.9 })
          .bindTooltip(`seq ${last.seq}, heading ${fmtNum((last.heading_rad * 180) / Math.PI, 0)} deg`)
          .addTo(map),
        "vehicle-pose",
      );
    }
  }

  function factRows(p) {
    const llm = p.llm || {};
    const llmText = !p.llm
      ? ""
      : llm.status + (llm.model ? " (" + llm.model + ")" : "") + (llm.reason ? ": " + llm.reason : "");
    const pred = p.predicted || {};
    const rows = [
      ["platform", p.platform + " / " + p.vehicle_id],
      ["planner", p.planner],
      ["LLM", llmText],
      ["plan time", p.plan_time_s === null ? "" : fmtNum(p.plan_time_s, 2) + " s" + (p.timings && p.timings.compiled === false ? " (eager)" : "")],
      ["predicted goal distance", pred.d_goal_m === undefined ? "" : fmtNum(pred.d_goal_m, 2) + " m"],
      ["safety", p.safety ? (p.safety.safe ? "safe" : "unsafe: " + (p.safety.warnings || []).join("; ")) : ""],
      ["phase", (p.progress && p.progress.phase) || ""],
      ["error", p.error || ""],
    ];
    const out = rows.filter(([, v]) => v).flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { "data-testid": "fact-" + k.replace(/ /g, "-"), text: v })]);
    if (p.map_check && p.map_check.map_id) {
      const link = el("a", { href: "#/maps/" + encodeURIComponent(p.map_check.map_id), "data-testid": "fact-map", text: p.map_check.status });
      out.push(el("dt", { text: "map" }), el("dd", {}, link));
    }
    return out;
  }

  function renderPlan(view) {
    const p = view.doc;
    $("plan-title").textContent = p.name + " \u00b7 " + p.id;
    const s = $("plan-status");
    s.textContent = p.status;
    s.className = "status " + p.status;
    $("cancel").classList.toggle("hidden", !(st.role === "operator" && (p.status === "queued" || p.status === "running")));
    $("plan-facts").replaceChildren(...factRows(p));
    const last = view.reports[view.reports.length - 1];
    const executed = last ? (last.elapsed_s === null ? last.step_index : last.step_index - 1) : -1;
    $("steps-body").replaceChildren(
      ...(p.steps || []).map((step, i) => {
        const flying = last && i === last.step_index && last.elapsed_s !== null;
        const state = i <= executed ? "executed" : flying ? "flying" : "pending";
        return el("tr", {}, el("td", { text: String(i) }), el("td", { text: step.macro }), el("td", { text: fmtNum(step.duration, 2) + " s" }), el("td", { class: state, text: state }));
      }),
    );
    $("phases").replaceChildren(phasePlot(p.phases || []));
    $("replan-log").replaceChildren(
      ...view.reports.map((r) => {
        const verdict = el("td", { class: r.accepted ? "accepted" : "rejected", text: r.accepted ? "accepted" : "rejected" });
        verdict.title = r.reason;
        const step = String(r.step_index) + (r.elapsed_s === null ? "" : " +" + fmtNum(r.elapsed_s, 1) + " s");
        return el("tr", { "data-testid": "replan-row" }, el("td", { text: String(r.seq) }), el("td", { text: step }), verdict, el("td", { text: fmtNum(r.threshold, 2) }), el("td", { text: fmtNum(r.warm_total_s, 1) + " \u2192 " + fmtNum(r.new_total_s, 1) }));
      }),
    );
    drawPlan(view);
  }

  function phasePlot(phases) {
    const NS = "http://www.w3.org/2000/svg";
    const W = 420, ROW = 20, LABEL = 150;
    const svg = document.createElementNS(NS, "svg");
    svg.setAttribute("class", "phases");
    svg.setAttribute("width", String(W));
    svg.setAttribute("height", String(Math.max(ROW, ROW * phases.length + 4)));
    const finite = phases.map((ph) => ph.best_J).filter((j) => Number.isFinite(j));
    const top = Math.max(...finite, 1e-9);
    phases.forEach((ph, i) => {
      const y = 2 + i * ROW;
      const text = (x, s) => {
        const t = document.createElementNS(NS, "text");
        t.setAttribute("x", String(x));
        t.setAttribute("y", String(y + 13));
        t.textContent = s;
        svg.append(t);
      };
      text(2, ph.phase);
      const bar = document.createElementNS(NS, "rect");
      const w = Number.isFinite(ph.best_J) ? Math.max(1, ((W - LABEL - 70) * ph.best_J) / top) : 0;
      bar.setAttribute("class", "bar");
      bar.setAttribute("x", String(LABEL));
      bar.setAttribute("y", String(y + 3));
      bar.setAttribute("width", String(w));
      bar.setAttribute("height", String(ROW - 6));
      svg.append(bar);
      text(LABEL + w + 4, fmtNum(ph.best_J, 3));
    });
    return svg;
  }

  async function fetchReports(view) {
    const doc = await (await api(`/v1/plans/${view.id}/telemetry?after_seq=${view.lastSeq}`)).json();
    if (doc.reports.length) {
      view.reports.push(...doc.reports);
      view.lastSeq = doc.last_seq;
    }
  }

  // Server-sent events through fetch (EventSource cannot send the key header); reconnects with
  // backoff from the last event id until the plan is final and its execution over.
  async function follow(view) {
    let backoff = 1000;
    let lastId = "";
    const streamState = $("stream-state");
    while (st.plan === view) {
      try {
        const headers = { Accept: "text/event-stream", ...(lastId ? { "Last-Event-ID": lastId } : {}) };
        const r = await api(`/v1/plans/${view.id}/events?follow=true`, { headers, signal: view.abort.signal });
        streamState.textContent = "live";
        backoff = 1000;
        const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
        let buf = "";
        for (;;) {
          const { value, done } = await reader.read();
          if (done) break;
          buf += value;
          let cut;
          while ((cut = buf.indexOf("\n\n")) >= 0) {
            const block = buf.slice(0, cut);
            buf = buf.slice(cut + 2);
            const ev = { event: "message", data: "" };
            for (const line of block.split("\n")) {
              if (line.startsWith("event: ")) ev.event = line.slice(7);
              else if (line.startsWith("id: ")) lastId = line.slice(4);
              else if (line.startsWith("data: ")) ev.data += line.slice(6);
            }
            if (ev.event === "plan" && st.plan === view) {
              view.doc = JSON.parse(ev.data);
              await fetchReports(view);
              renderPlan(view);
            }
          }
        }
        const p = view.doc;
        if (p && (p.status === "failed" || p.status === "cancelled" || p.status === "succeeded")) {
          streamState.textContent = p.status === "succeeded" ? "execution over" : "final";
          return; // the stream ends after a final status (succeeded: after the execution)
        }
      } catch (e) {
        if (view.abort.signal.aborted || e.status === 401 || e.status === 403 || e.status === 404) return;
      }
      if (st.plan !== view) return;
      streamState.textContent = `reconnecting in ${Math.round(backoff / 1000)} s`;
      await new Promise((ok) => setTimeout(ok, backoff));
      backoff = Math.min(MAX_BACKOFF_MS, backoff * 2);
    }
  }

  async function cancelPlan() {
    const view = st.plan;
    if (!view) return;
    try {
      const r = await api(`/v1/plans/${view.id}/cancel`, { method: "POST" });
      view.doc = await r.json();
      renderPlan(view);
      show("Plan cancelled.", "info");
    } catch (e) {
      if (e.status === 409) show("Cannot cancel (409): " + e.message);
    }
  }

  // ---- maps view -------------------------------------------------------------------------------
  const CELL_COLOURS = {
    open_water: "#81d4fa",
    navigable_channel: "#0288d1",
    shallow_water: "#fff176",
    submerged_rock: "#8d6e63",
    surface_obstacle: "#e53935",
    restricted_zone: "#ab47bc",
  };
  const REVIEW_BELOW = 0.7; // services/mapping/classes.py

  async function listMaps() {
    try {
      const page = await (await api("/v1/maps?limit=" + PAGE_SIZE)).json();
      $("maps-body").replaceChildren(
        ...page.items.map((m) =>
          el(
            "tr",
            { class: "plan-row", "data-testid": "map-row", "data-map-id": m.id, onclick: () => (location.hash = "#/maps/" + m.id) },
            el("td", { class: "status " + m.status, text: m.status }),
            el("td", { text: m.name }),
            el("td", { text: m.classifier || "" }),
            el("td", { text: m.forecast_source || "" }),
            el("td", { text: m.boxes ? String(m.boxes.length) : "" }),
            el("td", { text: fmtTime(m.created_at) }),
          ),
        ),
      );
    } catch (e) {
      if (!(e instanceof HttpError)) show("Cannot reach the service: " + e.message);
    }
  }

  async function openMap(id) {
    $("map-id").value = id;
    let m, grid;
    try {
      m = await (await api(`/v1/maps/${id}`)).json();
      grid = await (await api(`/v1/maps/${id}/cells`)).json();
    } catch (e) {
      if (e.status === 404) show("No such map (404): " + id);
      return;
    }
    if (st.chart) st.chart.remove();
    const chart = newMap("chart", false);
    st.chart = chart;
    // the raster where it lies: top-left corner, then down (south) and right (east)
    const [n0, e0] = grid.top_left_ned;
    const raster = [[n0 - grid.height_px * grid.m_per_px, e0], [n0, e0 + grid.width_px * grid.m_per_px]];
    chart.fitBounds(L.latLngBounds(raster)); // first: Leaflet adds layers once the map has a view
    const blob = await (await api(`/v1/maps/${id}/image`)).blob();
    if (st.chart !== chart) return;
    const overlay = L.imageOverlay(URL.createObjectURL(blob), raster, { opacity: 0.55 }).addTo(chart);
    tagged(overlay, "map-raster");
    const cellLayer = L.layerGroup().addTo(chart);
    const renderer = L.canvas({ padding: 0.2 }); // thousands of cells: one canvas, not SVG nodes
    let review = 0;
    for (const [row, col, cls, conf, turbine] of grid.cells) {
      const n = n0 - row * grid.cell_m;
      const e = e0 + col * grid.cell_m;
      const low = conf !== null && conf < REVIEW_BELOW;
      review += low ? 1 : 0;
      L.rectangle([[n - grid.cell_m, e], [n, e + grid.cell_m]], {
        renderer,
        stroke: low || turbine,
        color: low ? "#ff9800" : "#212121",
        weight: 1,
        fillColor: CELL_COLOURS[cls] || "#9e9e9e",
        fillOpacity: 0.5,
      }).addTo(cellLayer);
    }
    for (const b of m.boxes || []) {
      const [n, e] = b.center;
      const [hn, he] = b.half;
      L.rectangle([[n - hn, e - he], [n + hn, e + he]], { pane: "boxes", color: "#b71c1c", weight: 2, fill: false })
        .bindTooltip(tip(b.label || "obstacle"))
        .addTo(chart);
    }
    const counts = Object.entries(m.class_counts || {}).map(([k, v]) => `${k} ${v}`).join(", ");
    const rows = [
      ["status", m.status],
      ["classifier", m.classifier || ""],
      ["forecast", m.forecast_source || ""],
      ["classes", counts],
      ["cells drawn", String(grid.cells.length) + (review ? `, ${review} for review (orange)` : "")],
      ["max wave Hs", m.max_wave_hs === null ? "" : fmtNum(m.max_wave_hs, 2) + " m"],
      ["boxes", String((m.boxes || []).length)],
      ["summary", m.summary || ""],
      ["error", m.error || ""],
    ];
    $("map-facts").replaceChildren(
      ...rows.filter(([, v]) => v).flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { "data-testid": "map-" + k.replace(/ /g, "-"), text: v })]),
    );
    $("map-legend").replaceChildren(
      ...Object.entries(CELL_COLOURS).map(([k, c]) => {
        const sw = el("span", { class: "swatch" });
        sw.style.background = c; // CSSOM, allowed under the page's style-src
        return el("li", {}, sw, el("span", { text: " " + k.replace(/_/g, " ") }));
      }),
    );
    $("map-review").replaceChildren(...(m.review || []).map((c) => el("li", { text: c })));
  }

  // ---- routing ---------------------------------------------------------------------------------
  function leaveViews() {
    clearTimeout(st.listTimer);
    if (st.plan) {
      st.plan.abort.abort();
      st.plan = null;
    }
  }

  function route() {
    if (!st.key || !st.role) return;
    leaveViews();
    for (const v of document.querySelectorAll(".view")) v.classList.add("hidden");
    const [, what, id] = (location.hash || "#/plans").split("/");
    if (what === "plans" && id) {
      $("plan-view").classList.remove("hidden");
      $("stream-state").textContent = "connecting";
      openPlan(decodeURIComponent(id));
    } else if (what === "maps") {
      $("maps-view").classList.remove("hidden");
      listMaps();
      if (id) openMap(decodeURIComponent(id));
    } else {
      $("plans-view").classList.remove("hidden");
      st.listTag = null;
      loadList();
    }
  }

  async function start() {
    try {
      st.config = await (await fetch("/ui/config.json")).json();
    } catch (_) {
      /* no basemap */
    }
    $("signin").addEventListener("submit", (ev) => {
      ev.preventDefault();
      const key = $("api-key").value.trim();
      $("api-key").value = "";
      if (key) signIn(key);
    });
    $("signout").addEventListener("click", signOut);
    $("cancel").addEventListener("click", cancelPlan);
    $("page-older").addEventListener("click", () => {
      if (!st.nextCursor) return;
      st.cursors.push(st.nextCursor);
      st.listTag = null;
      loadList();
    });
    $("page-newest").addEventListener("click", resetList);
    for (const id of ["f-status", "f-platform"]) $(id).addEventListener("change", resetList);
    $("f-vehicle").addEventListener("change", resetList);
    $("filters").addEventListener("submit", (ev) => {
      ev.preventDefault();
      resetList();
    });
    $("map-open").addEventListener("submit", (ev) => {
      ev.preventDefault();
      const id = $("map-id").value.trim();
      if (id) location.hash = "#/maps/" + encodeURIComponent(id);
    });
    window.addEventListener("hashchange", route);
    pollHealth();
    setInterval(pollHealth, HEALTH_POLL_MS);
    if (st.key) signIn(st.key);
    else show("Paste an API key (a viewer key is enough) and press Enter.", "info");
  }

  document.addEventListener("DOMContentLoaded", start);
})();
