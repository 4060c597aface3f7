// gridplan viewer, zones as map layers (issue 24 items 2 and 5): keepout zones, temporary obstacles
// and speed zones drawn with the map tool's draw tool, saved with POST /maps/{id}/layers, listed
// (GET /maps/{id}/layers) with a checkbox each (whether plans use it) and a delete button, and drawn
// over the map under the path. Also the versions of the map in a small select. Loaded after
// viewer-map.js and before viewer.js, whose globals (state, $, api, edits, ...) it uses when it runs.
"use strict";

const ZONE_KINDS = {
  keepout: { label: "keepout", fill: "rgba(229, 57, 53, 0.30)", line: "#c62828" },
  obstacles: { label: "temporary obstacle", fill: "rgba(251, 140, 0, 0.75)", line: "#e65100" },
  speed: { label: "speed zone", fill: "rgba(30, 136, 229, 0.32)", line: "#1565c0" },
  costmap: { label: "costmap", fill: "rgba(142, 36, 170, 0.30)", line: "#6a1b9a" }, // a mask: listed, not drawn
};
const BLOCKING = ["keepout", "obstacles"]; // what a matrix or a tour takes (they refuse speed zones)
const CENTRE_TOL = 1e-7; // a centre on a polygon's edge is inside (service/maps/changes.py)

// shapes: the unsaved zone, each {rect} | {cells} | {polygon} in cells; poly: the polygon being clicked;
// layers: the map's layers as GET /maps/{id}/layers answers them; used: ids of the layers plans use;
// seen: ids listed before (a new one starts ticked unless expired); cells: id -> covered cell indices
const zones = { shapes: [], poly: null, busy: false, layers: [], used: new Set(), seen: new Set(), cells: new Map(), gen: 0, mapId: null };

function zoneTarget() { return $("#edit-target").value === "zone"; }
function zoneMode() { return editMode() && zoneTarget(); }
function zoneKind() { return $("#zone-kind").value; }

/** The ids of the ticked layers still listed and in force (of `kinds` only, when given). */
function usedLayerIds(kinds = null) {
  return zones.layers
    .filter((l) => zones.used.has(l.id) && !layerExpired(l) && (!kinds || kinds.includes(l.kind)))
    .map((l) => l.id);
}

function layerExpired(l) {
  return Boolean(l.expired || (l.expires_at && Date.parse(l.expires_at) <= Date.now()));
}

// ---------------------------------------------------------------- which cells a zone covers (as the API rasterises it)

/** Cells whose centres lie in the closed polygon `pts` (grid coordinates): even-odd, the boundary included. */
function polygonCells(pts, w, h, out) {
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  const x0 = Math.max(0, Math.ceil(Math.min(...xs) - CENTRE_TOL)), x1 = Math.min(w - 1, Math.floor(Math.max(...xs) + CENTRE_TOL));
  const y0 = Math.max(0, Math.ceil(Math.min(...ys) - CENTRE_TOL)), y1 = Math.min(h - 1, Math.floor(Math.max(...ys) + CENTRE_TOL));
  const n = pts.length;
  const onEdge = (x, y) => {
    for (let i = 0; i < n; i++) {
      const [ax, ay] = pts[i], [bx, by] = pts[(i + 1) % n], dx = bx - ax, dy = by - ay, L = dx * dx + dy * dy;
      const t = L ? Math.max(0, Math.min(1, ((x - ax) * dx + (y - ay) * dy) / L)) : 0;
      if (Math.hypot(ax + t * dx - x, ay + t * dy - y) <= CENTRE_TOL) return true;
    }
    return false;
  };
  for (let y = y0; y <= y1; y++) {
    for (let x = x0; x <= x1; x++) {
      let inside = false;
      for (let i = 0, j = n - 1; i < n; j = i++) {
        const [ax, ay] = pts[i], [bx, by] = pts[j];
        if ((ay > y) !== (by > y) && x < ax + ((y - ay) * (bx - ax)) / (by - ay)) inside = !inside;
      }
      if (inside || onEdge(x, y)) out.add(y * w + x);
    }
  }
}

/** The cells (indices y * width + x) a layer's request covers, or null when it cannot be drawn here (a mask). */
function definitionCells(def) {
  const m = state.map, w = m.width, h = m.height, out = new Set();
  const metres = def.units === "metres";
  if (metres && !state.frame) return null;
  const g = (p) => (metres ? toGrid(p) : p);
  const shapes = [...(def.zones || []), ...(def.polygons || []).map((polygon) => ({ polygon }))];
  if (!shapes.length) return null;
  for (const z of shapes) {
    if (z.rect) {
      const [x0, y0, x1, y1] = z.rect;
      if (metres) polygonCells([[x0, y0], [x1, y0], [x1, y1], [x0, y1]].map(g), w, h, out);
      else for (let y = Math.max(0, y0); y <= Math.min(h - 1, y1); y++) for (let x = Math.max(0, x0); x <= Math.min(w - 1, x1); x++) out.add(y * w + x);
    } else if (z.polygon) {
      polygonCells(z.polygon.map(g), w, h, out);
    } else if (z.cells) {
      for (const p of z.cells) {
        const [x, y] = g(p).map(Math.round);
        if (x >= 0 && y >= 0 && x < w && y < h) out.add(y * w + x);
      }
    }
  }
  return Int32Array.from(out);
}

// ---------------------------------------------------------------- drawing a zone with the draw tool

/** A pointer went down in zone mode with the polygon tool: a vertex, or (on the first vertex) the polygon closed. */
function polygonClick(panel, px, py) {
  const v = panel.view || viewOf(panel), h = state.map.height;
  let X = (px - v.ox) / v.s - 0.5, Y = (py - v.oy) / v.s - 0.5;
  if (yUp()) Y = h - 1 - Y;
  const pt = [Number(X.toFixed(2)), Number(Y.toFixed(2))];
  const poly = zones.poly || (zones.poly = []);
  if (poly.length >= 3) {
    const [a, b] = toCanvas(panel, poly[0]);
    if (Math.hypot(a - px, b - py) <= 10) { closePolygon(); return; }
  }
  poly.push(pt);
  zonesChanged();
}

function closePolygon() {
  const poly = zones.poly;
  zones.poly = null;
  if (poly && poly.length >= 3) zones.shapes.push({ polygon: poly });
  zonesChanged();
}

/** A rectangle or a stroke ended in zone mode. */
function zoneDragEnded(dr) {
  zones.shapes.push(dr.rect ? { rect: dr.rect } : { cells: dr.cells });
  zonesChanged();
}

function discardZone() {
  zones.shapes = [];
  zones.poly = null;
  zonesChanged();
}

function zonesChanged() {
  const n = zones.shapes.length, out = $("#zone-count");
  const cells = state.map ? definitionCells({ zones: zones.shapes }) : null;
  out.textContent = n || zones.poly
    ? `unsaved zone: ${n} shape${n === 1 ? "" : "s"}${cells ? ` (${cells.length} cells)` : ""}${zones.poly ? `, a polygon of ${zones.poly.length} vertices open (click its first vertex to close it)` : ""}`
    : "no unsaved zone";
  out.dataset.shapes = String(n);
  out.dataset.cells = cells ? String(cells.length) : "0";
  $("#zone-save").disabled = zones.busy || !n;
  $("#zone-discard").disabled = zones.busy || !(n || zones.poly);
  $("#zone-close").disabled = !(zones.poly && zones.poly.length >= 3);
  drawAll();
}

/** The fields of the chosen kind: an expiry for obstacles, a limit for a speed zone. */
function zoneFields() {
  const kind = zoneKind();
  $("#zone-expiry-label").hidden = kind !== "obstacles";
  $("#zone-speed-label").hidden = kind !== "speed";
  const zone = zoneTarget();
  $("#zone-fields").hidden = !zone;
  $("#edit-action-label").hidden = zone;
  $("#edit-save").hidden = $("#edit-discard").hidden = $("#edit-count").hidden = zone;
  const poly = $("#edit-tool option[value=polygon]");
  poly.disabled = !zone; // PATCH takes polygons too, but the version tool draws rectangles and cells
  if (!zone && $("#edit-tool").value === "polygon") $("#edit-tool").value = "rect";
  drawAll();
}

/** The unsaved zone, the polygon being drawn and the rectangle or stroke being dragged, in the kind's colour. */
function drawZoneDraft(g, panel, v) {
  const style = ZONE_KINDS[zoneKind()] || ZONE_KINDS.keepout;
  const all = edits.drag && edits.drag.zone ? [...zones.shapes, edits.drag] : zones.shapes;
  const cells = all.length ? definitionCells({ zones: all.map((s) => (s.rect ? { rect: s.rect } : s.cells ? { cells: s.cells } : { polygon: s.polygon })) }) : null;
  if (cells) {
    g.fillStyle = style.fill;
    fillCells(g, v, cells);
  }
  g.strokeStyle = style.line;
  g.lineWidth = 2;
  g.setLineDash([5, 3]);
  for (const s of all) if (s.polygon) polyPath(g, panel, s.polygon, true);
  if (zones.poly && zones.poly.length) {
    polyPath(g, panel, zones.poly, false);
    const [a, b] = toCanvas(panel, zones.poly[0]);
    g.setLineDash([]);
    g.strokeRect(a - 4, b - 4, 8, 8); // the first vertex: click it to close
  }
  g.setLineDash([]);
}

function polyPath(g, panel, pts, closed) {
  g.beginPath();
  pts.forEach((p, i) => { const [a, b] = toCanvas(panel, p); if (i) g.lineTo(a, b); else g.moveTo(a, b); });
  if (closed) g.closePath();
  g.stroke();
}

/** Fill the squares of `cells` (indices) that are in view, each at least a pixel. */
function fillCells(g, v, cells) {
  const m = state.map, w = m.width, h = m.height, up = yUp(), r = visibleCells(v);
  const size = Math.max(1, v.s);
  g.beginPath();
  for (const i of cells) {
    const x = i % w, y = (i - x) / w, Y = up ? h - 1 - y : y;
    if (x < r.x0 || x > r.x1 || Y < r.y0 || Y > r.y1) continue;
    g.rect(v.ox + x * v.s, v.oy + Y * v.s, size, size);
  }
  g.fill();
}

let hatchPattern = null;

/** Keepout's red hatch: diagonal lines over a light red. */
function hatch(g) {
  if (hatchPattern) return hatchPattern;
  const c = document.createElement("canvas");
  c.width = c.height = 8;
  const p = c.getContext("2d");
  p.fillStyle = ZONE_KINDS.keepout.fill;
  p.fillRect(0, 0, 8, 8);
  p.strokeStyle = ZONE_KINDS.keepout.line;
  p.lineWidth = 1.5;
  p.beginPath();
  p.moveTo(0, 8); p.lineTo(8, 0);
  p.moveTo(-2, 2); p.lineTo(2, -2);
  p.moveTo(6, 10); p.lineTo(10, 6);
  p.stroke();
  hatchPattern = g.createPattern(c, "repeat");
  return hatchPattern;
}

/** Every listed layer in force over the map, in its kind's colour (unticked ones faint), then the unsaved zone. */
function drawZones(g, panel, v) {
  const canvas = $("canvas", panel), drawn = [];
  for (const l of [...zones.layers].reverse()) { // oldest first, the newest on top
    const cells = zones.cells.get(l.id);
    if (!cells || layerExpired(l)) continue;
    g.save();
    g.globalAlpha = zones.used.has(l.id) ? 1 : 0.35;
    g.fillStyle = l.kind === "keepout" ? hatch(g) : ZONE_KINDS[l.kind].fill;
    fillCells(g, v, cells);
    g.restore();
    drawn.push(l.id);
  }
  canvas.dataset.zoneLayers = drawn.join(",");
  if (zoneTarget()) drawZoneDraft(g, panel, v);
}

// ---------------------------------------------------------------- the map's layers: saved, listed, ticked, deleted

/** POST /maps/{id}/layers with the unsaved zone; the new layer is listed and ticked (results cleared). */
async function saveZone() {
  if (zones.busy || !zones.shapes.length || !state.map) return;
  const kind = zoneKind(), name = $("#zone-name").value.trim();
  const body = { kind, units: "cells", zones: zones.shapes.map((s) => (s.rect ? { rect: s.rect } : s.cells ? { cells: s.cells } : { polygon: s.polygon })) };
  if (name) body.name = name;
  if (kind === "obstacles") {
    const minutes = Number($("#zone-expiry").value);
    if (minutes > 0) body.expires_in_s = Math.round(minutes * 60);
  }
  if (kind === "speed") body.speed_limit = Number($("#zone-speed").value);
  const post = (id) => api(`/maps/${id}/layers`, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  const info = $("#layer-status");
  zones.busy = true;
  zonesChanged();
  info.textContent = "saving the layer…";
  info.className = "";
  try {
    let out;
    try {
      out = await post(state.map.id);
    } catch (err) { // a map the service does not store yet: store it (the same id), then add the layer
      if (err.status !== 404 || err.body && err.body.code !== "not_found") throw err;
      await api("/maps", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ grid: state.map.grid }) });
      out = await post(state.map.id);
    }
    zones.shapes = [];
    zones.poly = null;
    zones.used.add(out.id);
    await loadLayers();
    layersChanged();
    info.textContent = `saved ${ZONE_KINDS[out.kind].label} layer ${out.name ? `“${out.name}” ` : ""}(${out.id}): ${out.covered_cells} cells; plans use it while it is ticked`;
  } catch (err) {
    info.textContent = `not saved: ${err.status === 401 ? `${err.message}: enter an API key at the top` : err.message}`;
    info.className = "error";
  } finally {
    zones.busy = false;
    zonesChanged();
  }
}

/** GET /maps/{id}/layers for the map shown: the list, and each layer's cells for the drawing. */
async function loadLayers() {
  const m = state.map;
  if (!m) return;
  const gen = ++zones.gen;
  let listed = [];
  try {
    listed = (await api(`/maps/${m.id}/layers`)).layers;
  } catch (err) {
    if (err.status !== 404) { $("#layer-status").textContent = `layers: ${err.message}`; $("#layer-status").className = "error"; }
  }
  if (gen !== zones.gen || m !== state.map) return; // another map meanwhile
  const before = new Set(zones.used);
  zones.layers = listed;
  zones.cells = new Map(listed.map((l) => [l.id, definitionCells(l.request)]));
  zones.used = new Set(listed.filter((l) => (zones.seen.has(l.id) ? before.has(l.id) : !layerExpired(l))).map((l) => l.id));
  listed.forEach((l) => zones.seen.add(l.id));
  zones.mapId = m.id;
  showLayers();
  drawAll();
}

function expiryText(l) {
  if (layerExpired(l)) return "expired";
  if (!l.expires_at) return "no expiry";
  const at = new Date(l.expires_at), min = Math.max(0, (at - Date.now()) / 60000);
  return `expires ${at.toLocaleTimeString([], { hour: "2-digit", minute: "2-digit" })} (in ${min < 1 ? "under a minute" : `${Math.round(min)} min`})`;
}

function showLayers() {
  const list = $("#layer-list");
  list.replaceChildren();
  $("#layers-none").hidden = zones.layers.length > 0;
  for (const l of zones.layers) {
    const li = document.createElement("li");
    Object.assign(li.dataset, { layerId: l.id, kind: l.kind, covered: String(l.covered_cells), expired: layerExpired(l) ? "1" : "0" });
    const use = document.createElement("input");
    use.type = "checkbox";
    use.className = "layer-use";
    use.checked = zones.used.has(l.id);
    use.disabled = layerExpired(l);
    use.setAttribute("aria-label", `plans use layer ${l.name || l.id}`);
    use.addEventListener("change", () => {
      if (use.checked) zones.used.add(l.id); else zones.used.delete(l.id);
      layersChanged();
    });
    const label = document.createElement("label");
    const swatch = document.createElement("span");
    swatch.className = `swatch zone-${l.kind}`;
    swatch.setAttribute("aria-hidden", "true");
    const cells = zones.cells.get(l.id);
    const pct = (v) => `${Number((v * 100).toPrecision(4))} %`;
    const extra = l.kind !== "speed" ? ""
      : l.speeds ? ` · speeds ${l.speeds.map(pct).join(", ")}` // a speed filter mask: one limit per value
        : l.speed ? ` · ${pct(l.speed)} speed` : ` · cost ${l.cost}`;
    const text = document.createElement("span");
    text.className = "layer-text";
    text.textContent = `${l.name || "(no name)"} · ${ZONE_KINDS[l.kind].label} · ${l.covered_cells} cells${extra} · ${expiryText(l)}${cells ? "" : " · not drawn (a mask)"}`;
    text.title = l.id + (l.map_id !== (state.map && state.map.id) ? ` (on the version ${l.map_id.slice(0, 12)}… it was made from)` : "");
    label.append(use, swatch, text);
    const del = document.createElement("button");
    del.type = "button";
    del.className = "layer-delete";
    del.textContent = "Delete";
    del.setAttribute("aria-label", `delete layer ${l.name || l.id}`);
    del.addEventListener("click", () => deleteLayer(l));
    li.append(label, del);
    list.append(li);
  }
  list.dataset.used = usedLayerIds().join(",");
}

async function deleteLayer(l) {
  const info = $("#layer-status");
  try {
    await api(`/maps/${l.map_id}/layers/${l.id}`, { method: "DELETE" });
    const used = zones.used.delete(l.id);
    await loadLayers();
    if (used) layersChanged();
    info.textContent = `deleted layer ${l.name ? `“${l.name}” ` : ""}(${l.id})`;
    info.className = "";
  } catch (err) {
    info.textContent = `not deleted: ${err.message}`;
    info.className = "error";
  }
}

/** The layers plans use changed: every result planned with the others goes. */
function layersChanged() {
  $("#layer-list").dataset.used = usedLayerIds().join(",");
  resultsStale();
  clearFleetResult();
  drawAll();
}

/** A plan that failed closed_environment: the layers that cut every way, named in the panel. */
function showCutBy(panel, layers) {
  const el = $(".layers-cut", panel);
  if (!layers || !layers.length) return;
  el.textContent = "No way through: cut by " + layers.map((l) => `${ZONE_KINDS[l.kind] ? ZONE_KINDS[l.kind].label : l.kind} layer ${l.name ? `“${l.name}” ` : ""}(${l.id})`).join(", ")
    + ". Untick it to plan without it.";
  el.dataset.layers = layers.map((l) => l.id).join(",");
  el.hidden = false;
}

// ---------------------------------------------------------------- versions of the map

/** GET /maps/{id}/versions: the lineage in a select (root first), the map shown selected. */
async function loadVersions() {
  const m = state.map, sel = $("#version-select");
  if (!m) return;
  let out = null;
  try { out = await api(`/maps/${m.id}/versions`); } catch { out = null; }
  if (m !== state.map) return;
  const versions = out ? out.versions : [];
  sel.replaceChildren(...versions.map((ver) => {
    const o = document.createElement("option");
    o.value = ver.id;
    const eff = ver.change && ver.change.effect;
    o.textContent = `${"· ".repeat(ver.depth)}${ver.id.slice(0, 12)}… ${ver.depth ? `(${eff ? `+${eff.blocked} −${eff.freed}` : "changed"})` : "(uploaded)"}${ver.id === out.latest ? " latest" : ""}`;
    return o;
  }));
  sel.value = m.id;
  $("#version-select-label").hidden = versions.length < 2;
}

function installZones() {
  $("#edit-target").addEventListener("change", () => { zoneFields(); zonesChanged(); });
  $("#zone-kind").addEventListener("change", () => { zoneFields(); zonesChanged(); });
  $("#zone-save").addEventListener("click", saveZone);
  $("#zone-discard").addEventListener("click", discardZone);
  $("#zone-close").addEventListener("click", closePolygon);
  $("#version-select").addEventListener("change", (e) => {
    const id = e.target.value;
    if (state.map && id !== state.map.id) loadMap(id, null, null, { start: state.start, goal: state.goal }).catch((err) => setStatus(err.message, true));
  });
  setInterval(() => { if (zones.layers.some((l) => l.expires_at)) showLayers(); }, 15000); // the minutes left, and expiries
  zoneFields();
  zonesChanged();
}
