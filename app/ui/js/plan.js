// A plan: its map (boxes, predicted path, executed track, last pose), steps, replan log,
// optimizer phases and LLM status, followed live through the plan's event stream.
import { $, api, el, factItems, fmtNum, MAX_BACKOFF_MS, newMap, show, st, tagged, tip } from "./core.js";

export async function openPlan(id) {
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
  if (st.planMap) st.planMap.remove(); // one Leaflet map per container: the last plan's goes
  view.map = st.planMap = newMap("map", view.geo);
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
    : llm.status +
      (llm.model ? " (" + (llm.backend ? llm.backend + ": " : "") + llm.model + ")" : "") +
      (llm.reason ? ": " + llm.reason : "");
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
  const out = factItems(rows, "fact");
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

export async function cancelPlan() {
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
