// The plans list: newest first, filters, paging by cursor, re-read every 3 s with If-None-Match.
import { $, api, el, fmtNum, fmtTime, HttpError, LIST_POLL_MS, PAGE_SIZE, show, st } from "./core.js";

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

// Only the latest call renders and re-arms the poll: a filter change or leaving the view
// (``st.listGen += 1``) makes an answer still on its way stale.
export async function loadList() {
  clearTimeout(st.listTimer);
  const gen = ++st.listGen;
  try {
    const r = await api(listQuery(), { headers: st.listTag ? { "If-None-Match": st.listTag } : {} });
    if (gen !== st.listGen) return;
    if (r.status !== 304) {
      const page = await r.json();
      if (gen !== st.listGen) return;
      st.listTag = r.headers.get("ETag");
      renderList(page);
    }
  } catch (e) {
    if (gen !== st.listGen) return;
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

export function resetList() {
  st.cursors = [null];
  st.listTag = null;
  loadList();
}
