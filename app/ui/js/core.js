// The dashboard's shared pieces: state, DOM helpers, the API client, map helpers.
// The API key lives in sessionStorage and goes out as the X-API-Key header only; the page
// never writes HTML from data (textContent everywhere), so nothing a mission carries can run.

export const KEY_STORE = "wmplan.apiKey";
export const PAGE_SIZE = 100; // the API's largest page
export const LIST_POLL_MS = 3000;
export const HEALTH_POLL_MS = 5000;
export const MAX_BACKOFF_MS = 15000;
export const $ = (id) => document.getElementById(id);

export const st = {
  key: sessionStorage.getItem(KEY_STORE),
  role: null,
  config: { tile_url: null, tile_attribution: "" },
  cursors: [null], // cursor of each page seen; the last is the current page's
  listTag: null,
  listTimer: null,
  listGen: 0, // bumped by every list request and by leaving the list (stale answers drop)
  plan: null, // the open plan's view state
  planMap: null, // the plan view's Leaflet map (and chart: the maps view's)
  chart: null,
  chartUrl: null, // the maps view's raster as a blob: URL (revoked with its map)
};

export class HttpError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

// ---- small DOM helpers -------------------------------------------------------------------
export function el(tag, attrs = {}, ...kids) {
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
export const tip = (text) => el("span", { text }); // Leaflet writes a string tooltip as HTML
export const fmtTime = (iso) => (iso ? new Date(iso).toLocaleString() : "");
export const fmtNum = (x, d = 2) => (x === null || x === undefined ? "" : Number(x).toFixed(d));

// A definition list's items: each non-empty [label, value] as <dt>/<dd>, the <dd> findable as
// data-testid "<prefix>-<label with dashes>".
export function factItems(rows, prefix) {
  return rows
    .filter(([, v]) => v)
    .flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { "data-testid": prefix + "-" + k.replace(/ /g, "-"), text: v })]);
}

export function show(message, kind = "error") {
  const m = $("message");
  m.textContent = message;
  m.className = "message" + (kind === "info" ? " info" : "");
}
export const clearMessage = () => $("message").classList.add("hidden");

// ---- the API -------------------------------------------------------------------------------
// what the page does when the key is refused (main.js signs out)
export const hooks = { unauthorized: () => {} };

export async function api(path, opts = {}) {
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
    hooks.unauthorized();
    show("The API key was refused (401): " + detail + ". Paste a valid key.");
  } else if (r.status === 403) {
    show("This key may not do that (403): " + detail);
  }
  throw new HttpError(r.status, detail);
}

// ---- maps on a plain CRS or a basemap -------------------------------------------------------------------------------
export function newMap(id, geo) {
  const opts = geo ? { zoomSnap: 0.25, maxZoom: 22 } : { crs: L.CRS.Simple, minZoom: -4, maxZoom: 6, zoomSnap: 0.25 };
  const map = L.map(id, { ...opts, attributionControl: Boolean(geo) });
  const pane = map.createPane("boxes");
  pane.setAttribute("data-testid", "boxes");
  if (geo) L.tileLayer(st.config.tile_url, { attribution: st.config.tile_attribution, maxZoom: 22, maxNativeZoom: 19 }).addTo(map);
  return map;
}

export function tagged(layer, testid) {
  const e = layer.getElement && layer.getElement();
  if (e) e.setAttribute("data-testid", testid);
  return layer;
}
