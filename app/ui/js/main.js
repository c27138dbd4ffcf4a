// The dashboard's entry point: sign-in, the health strip, routing between the views.
import { cancelPlan, openPlan } from "./plan.js";
import { listMaps, openMap } from "./maps.js";
import { loadList, resetList } from "./plans.js";
import { $, api, clearMessage, el, HEALTH_POLL_MS, hooks, HttpError, KEY_STORE, show, st } from "./core.js";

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
        const label =
          k === "queue" && c.status === "ok"
            ? `queue ${c.waiting} waiting`
            : k === "llm" && c.backend
              ? `llm ${c.backend} ${c.status}`
              : `${k} ${c.status}`;
        const chip = el("span", { class: "chip " + cls, "data-testid": "health-" + k, text: label });
        chip.title = [c.model, c.effect || c.error].filter(Boolean).join(": ");
        return chip;
      }),
    );
  } catch (e) {
    box.replaceChildren(el("span", { class: "chip down", "data-testid": "health-service", text: "service unreachable" }));
  }
}

// ---- routing ---------------------------------------------------------------------------------
function leaveViews() {
  clearTimeout(st.listTimer);
  st.listGen += 1;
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

hooks.unauthorized = signOut;
