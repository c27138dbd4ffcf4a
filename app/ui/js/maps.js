// Maps: the list, and one ingested chart: its raster, classified cells, boxes and facts.
import { $, api, el, factItems, fmtNum, fmtTime, HttpError, newMap, PAGE_SIZE, show, st, tagged, tip } from "./core.js";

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

export async function listMaps() {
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

export async function openMap(id) {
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
  if (st.chartUrl) URL.revokeObjectURL(st.chartUrl);
  st.chartUrl = URL.createObjectURL(blob);
  const overlay = L.imageOverlay(st.chartUrl, raster, { opacity: 0.55 }).addTo(chart);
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
  $("map-facts").replaceChildren(...factItems(rows, "map"));
  $("map-legend").replaceChildren(
    ...Object.entries(CELL_COLOURS).map(([k, c]) => {
      const sw = el("span", { class: "swatch" });
      sw.style.background = c; // CSSOM, allowed under the page's style-src
      return el("li", {}, sw, el("span", { text: " " + k.replace(/_/g, " ") }));
    }),
  );
  $("map-review").replaceChildren(...(m.review || []).map((c) => el("li", { text: c })));
}
