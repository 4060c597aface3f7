// gridplan viewer, the map tool: the view (zoom, pan, exact cell picking), the layers drawn at any
// zoom (obstacles with their narrow gaps, the clearance margin, the cost layer), map edits saved as
// versions, and units. Loaded before viewer.js, whose globals (state, $, api, ...) these functions
// use when they run.
"use strict";

// ---------------------------------------------------------------- the view: one for every panel

// zoom: canvas pixels per cell over the panel's fit scale (1: the whole map);
// cx, cy: the point of the map at the middle of the drawing, in display cells (x right, y down as drawn)
const view = { zoom: 1, cx: null, cy: null, pan: false };
const MAX_PX_PER_CELL = 64;

/** The panel's drawing transform: fit scale, scale, the map area on the canvas and the map's origin in it. */
function viewOf(panel) {
  const m = state.map, s0 = cellSize(panel);
  const W = m.width * s0, H = m.height * s0;
  const zoom = Math.max(1, Math.min(view.zoom, maxZoom(s0)));
  const s = s0 * zoom;
  const cx = view.cx ?? m.width / 2, cy = view.cy ?? m.height / 2;
  return { s0, s, W, H, zoom, ox: M.left + W / 2 - cx * s, oy: M.top + H / 2 - cy * s };
}

function maxZoom(s0) { return Math.max(1, MAX_PX_PER_CELL / s0); }

/** Back to the whole map. */
function fitView() {
  view.zoom = 1;
  view.cx = view.cy = null;
}

/** Keep the middle of the drawing on the map (panning never loses it). */
function clampView(m) {
  view.cx = Math.max(0, Math.min(m.width, view.cx ?? m.width / 2));
  view.cy = Math.max(0, Math.min(m.height, view.cy ?? m.height / 2));
  if (view.zoom <= 1) fitView();
}

/** Zoom by `factor` about the canvas pixel (px, py) of `panel`: the point under it stays put. */
function zoomAt(panel, px, py, factor, quiet = false) {
  const m = state.map;
  if (!m) return;
  const v = viewOf(panel);
  const X = (px - v.ox) / v.s, Y = (py - v.oy) / v.s; // display cells under the pointer
  const zoom = Math.max(1, Math.min(maxZoom(v.s0), v.zoom * factor));
  const s = v.s0 * zoom;
  // keep (X, Y) at (px, py): px = M.left + W/2 - cx*s + X*s
  view.zoom = zoom;
  view.cx = X - (px - M.left - v.W / 2) / s;
  view.cy = Y - (py - M.top - v.H / 2) / s;
  clampView(m);
  if (!quiet) viewChanged();
}

/** Pan by (dx, dy) canvas pixels of `panel`. */
function panBy(panel, dx, dy, quiet = false) {
  const m = state.map, v = viewOf(panel);
  if (v.zoom <= 1) return;
  view.cx = (view.cx ?? m.width / 2) - dx / v.s;
  view.cy = (view.cy ?? m.height / 2) - dy / v.s;
  clampView(m);
  if (!quiet) viewChanged();
}

function zoomCentre(factor) {
  const panel = $(".panel");
  if (!panel || !state.map) return;
  const v = viewOf(panel);
  zoomAt(panel, M.left + v.W / 2, M.top + v.H / 2, factor);
}

function viewChanged() {
  drawAll();
  const panel = $(".panel");
  const out = $("#zoom-level");
  if (!panel || !state.map || !out) return;
  const v = viewOf(panel);
  out.textContent = `zoom ${Math.round(v.zoom * 100)} % · ${v.s >= 10 ? v.s.toFixed(0) : v.s.toPrecision(2)} px per cell`;
  out.dataset.zoom = String(v.zoom);
}

/** The range of display cells visible in the map area (clamped to the map). */
function visibleCells(v) {
  const m = state.map;
  const x0 = Math.max(0, Math.floor((M.left - v.ox) / v.s)), x1 = Math.min(m.width - 1, Math.floor((M.left + v.W - v.ox) / v.s));
  const y0 = Math.max(0, Math.floor((M.top - v.oy) / v.s)), y1 = Math.min(m.height - 1, Math.floor((M.top + v.H - v.oy) / v.s));
  return { x0, x1, y0, y1 };
}

// ---------------------------------------------------------------- layers of the map at any zoom

const layerCache = { map: null, gaps: null, margin: null, costs: null };

function cachedFor(m) {
  if (layerCache.map !== m) Object.assign(layerCache, { map: m, gaps: null, margin: null, costs: null });
  return layerCache;
}

/** Free cells in a gap at most `run` cells wide between two blocked cells, along a row or a column
 * (a door in a wall): drawn free even when a pixel holds several cells, so doors stay visible. */
function gapCells(run) {
  const m = state.map, c = cachedFor(m);
  if (c.gaps && c.gaps.run === run) return c.gaps.mask;
  const w = m.width, h = m.height, mask = new Uint8Array(w * h);
  const scan = (n, len, at) => { // one line of `len` cells, `at(i)` its cell index
    let i = 0;
    while (i < len) {
      if (m.flat[at(i)]) { i++; continue; }
      let j = i;
      while (j < len && !m.flat[at(j)]) j++;
      if (i > 0 && j < len && j - i <= run) for (let k = i; k < j; k++) mask[at(k)] = 1;
      i = j;
    }
  };
  for (let y = 0; y < h; y++) scan(y, w, (i) => y * w + i);
  for (let x = 0; x < w; x++) scan(x, h, (i) => i * w + x);
  c.gaps = { run, mask };
  return mask;
}

/** Free cells a clearance (or radius) `d` reaches into, at the resolution of cells: those with a
 * blocked cell within Chebyshev distance ceil(d). For drawings where a cell is under 2 pixels. */
function marginCells(d) {
  const m = state.map, c = cachedFor(m), k = Math.min(64, Math.ceil(d));
  if (c.margin && c.margin.k === k) return c.margin.mask;
  const w = m.width, h = m.height, rows = new Uint8Array(w * h), out = new Uint8Array(w * h);
  for (let y = 0; y < h; y++) { // dilate along rows (running count of blocked cells in the window)
    let n = 0;
    for (let x = -k; x < w; x++) {
      if (x + k < w && m.flat[y * w + x + k]) n++;
      if (x - k - 1 >= 0 && m.flat[y * w + x - k - 1]) n--;
      if (x >= 0) rows[y * w + x] = n > 0 ? 1 : 0;
    }
  }
  for (let x = 0; x < w; x++) { // then along columns
    let n = 0;
    for (let y = -k; y < h; y++) {
      if (y + k < h && rows[(y + k) * w + x]) n++;
      if (y - k - 1 >= 0 && rows[(y - k - 1) * w + x]) n--;
      if (y >= 0) out[y * w + x] = n > 0 && !m.flat[y * w + x] ? 1 : 0;
    }
  }
  c.margin = { k, mask: out };
  return out;
}

/** Nav2's inflation costs (DESIGN §1c), every length in cells: `radius` the robot's, `inflation`
 * how far costs reach, `scaling` per cell. d is the distance from a cell's centre to the nearest
 * blocked cell's square, computed exactly within the inflation radius: per column the nearest
 * blocked cell above or below, then the best column within reach. 254 blocked, 253 inscribed. */
function costLayer(radius, inflation, scaling) {
  const m = state.map, c = cachedFor(m), key = `${radius}|${inflation}|${scaling}`;
  if (c.costs && c.costs.key === key) return c.costs.values;
  const w = m.width, h = m.height, N = w * h, far = 1e9;
  const vert = new Float64Array(N); // per cell: vertical distance (in whole cells) to the nearest blocked cell of its column
  for (let x = 0; x < w; x++) {
    let last = -far;
    for (let y = 0; y < h; y++) { if (m.flat[y * w + x]) last = y; vert[y * w + x] = y - last; }
    last = far;
    for (let y = h - 1; y >= 0; y--) { if (m.flat[y * w + x]) last = y; vert[y * w + x] = Math.min(vert[y * w + x], last - y); }
  }
  const g = (t) => (t >= 1 ? t - 0.5 : 0); // from a centre to a square t cells away along one axis
  const reach = Math.ceil(inflation) + 1, values = new Uint8Array(N);
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const i = y * w + x;
      if (m.flat[i]) { values[i] = 254; continue; }
      let best = Infinity;
      for (let u = Math.max(0, x - reach); u <= Math.min(w - 1, x + reach); u++) {
        const k = vert[y * w + u];
        if (k >= far / 2) continue;
        const a = g(Math.abs(u - x)), b = g(k), d2 = a * a + b * b;
        if (d2 < best) best = d2;
      }
      const d = Math.sqrt(best);
      values[i] = d <= radius ? 253 : d <= inflation ? Math.round(252 * Math.exp(-scaling * (d - radius))) : 0;
    }
  }
  c.costs = { key, values };
  return values;
}

function costColour(v) { // 253 inscribed: strong; 1..252 a fading violet
  if (v >= 253) return [0xc5, 0x8f, 0xd8, 255];
  return [0xe1, 0xbe, 0xe7, Math.round(40 + 180 * (v / 252))];
}

/** A one-pixel-a-cell image of a layer (null for a cell means transparent). */
function layerImage(colourOf) {
  const m = state.map, cv = document.createElement("canvas");
  cv.width = m.width;
  cv.height = m.height;
  const g = cv.getContext("2d"), img = g.createImageData(m.width, m.height);
  for (let i = 0; i < m.width * m.height; i++) {
    const col = colourOf(i);
    if (col) img.data.set(col, 4 * i);
  }
  g.putImageData(img, 0, 0);
  return cv;
}

/** The margin radius drawn: the robot's radius (a disc) or the clearance (a square), in cells. */
function marginNow() {
  const r = robotRadiusCells();
  if (r > 0) return { d: r, round: true };
  return { d: lengthCells(Number($("#clearance").value) || 0), round: false };
}

/** Draw the map's layers (costs, margin, obstacles, unsaved edits) into the map area of `panel`. */
function drawLayers(g, panel, v) {
  const m = state.map, up = yUp(), { d, round } = marginNow();
  const costs = costsOn() ? costValues() : null;
  if (v.s < 1) { drawCompressed(g, v, d, costs); drawEdits(g, panel, v); return; }
  const blit = (img) => { // the one-pixel-a-cell image, cropped to what is visible, flipped when y is up
    const r = visibleCells(v);
    const sy = up ? m.height - 1 - r.y1 : r.y0, n = r.y1 - r.y0 + 1;
    g.save();
    g.translate(v.ox + r.x0 * v.s, v.oy + r.y0 * v.s);
    if (up) { g.translate(0, n * v.s); g.scale(1, -1); }
    g.drawImage(img, r.x0, sy, r.x1 - r.x0 + 1, n, 0, 0, (r.x1 - r.x0 + 1) * v.s, n * v.s);
    g.restore();
  };
  g.imageSmoothingEnabled = false;
  if (costs) {
    const c = cachedFor(m);
    if (!c.costImage || c.costImage.values !== costs) {
      c.costImage = { values: costs, img: layerImage((i) => (costs[i] && costs[i] < 254 ? costColour(costs[i]) : null)) };
    }
    blit(c.costImage.img);
  }
  if (d > 0) {
    g.fillStyle = COLOURS.margin;
    const r = visibleCells(v);
    if (v.s >= 2 && (r.x1 - r.x0 + 1) * (r.y1 - r.y0 + 1) <= 400000) { // exact: every visible blocked square, dilated
      const half = (0.5 + d) * v.s;
      g.beginPath();
      for (let Y = Math.max(0, r.y0 - Math.ceil(d)); Y <= Math.min(m.height - 1, r.y1 + Math.ceil(d)); Y++) {
        const y = up ? m.height - 1 - Y : Y, row = m.grid[y];
        for (let x = Math.max(0, r.x0 - Math.ceil(d)); x <= Math.min(m.width - 1, r.x1 + Math.ceil(d)); x++) {
          if (!row[x]) continue;
          const a = v.ox + (x + 0.5) * v.s, b = v.oy + (Y + 0.5) * v.s;
          if (round) g.roundRect(a - half, b - half, 2 * half, 2 * half, d * v.s);
          else g.rect(a - half, b - half, 2 * half, 2 * half);
        }
      }
      g.fill();
    } else { // under 2 px a cell: the cells the margin reaches into
      const c = cachedFor(m), mask = marginCells(d);
      if (!c.marginImage || c.marginImage.mask !== mask) {
        c.marginImage = { mask, img: layerImage((i) => (mask[i] ? [0xf2, 0xb8, 0xb8, 255] : null)) };
      }
      blit(c.marginImage.img);
    }
  }
  blit(state.image);
  drawEdits(g, panel, v);
}

/** Under one pixel a cell: each pixel of the map area shows the cells whose centres fall in it,
 * obstacles first, except that a narrow free gap (a door) wins, so that it stays visible. */
function drawCompressed(g, v, d, costs) {
  const m = state.map, up = yUp(), w = m.width;
  const W = Math.ceil(v.W), H = Math.ceil(v.H);
  const gaps = gapCells(Math.max(1, Math.ceil(2 / v.s)));
  const margin = d > 0 ? marginCells(d) : null;
  const cache = cachedFor(m);
  const key = [v.s, v.ox, v.oy, up, d, costs && cache.costs && cache.costs.key, W, H].join("|");
  if (!cache.compressed || cache.compressed.key !== key) {
    const flag = new Uint8Array(W * H), cost = new Uint8Array(W * H);
    const r = visibleCells(v);
    for (let Y = r.y0; Y <= r.y1; Y++) {
      const py = Math.floor(v.oy + (Y + 0.5) * v.s - M.top);
      if (py < 0 || py >= H) continue;
      const y = up ? m.height - 1 - Y : Y;
      for (let x = r.x0; x <= r.x1; x++) {
        const px = Math.floor(v.ox + (x + 0.5) * v.s - M.left);
        if (px < 0 || px >= W) continue;
        const i = y * w + x, k = py * W + px;
        if (m.flat[i]) flag[k] |= 1;
        else if (gaps[i]) flag[k] |= 2;
        else if (margin && margin[i]) flag[k] |= 4;
        if (costs && costs[i] < 254 && costs[i] > cost[k]) cost[k] = costs[i];
      }
    }
    const cv = document.createElement("canvas");
    cv.width = W;
    cv.height = H;
    const cg = cv.getContext("2d"), img = cg.createImageData(W, H);
    for (let k = 0; k < W * H; k++) {
      const f = flag[k];
      const col = f & 2 ? [255, 255, 255, 255] : f & 1 ? [0x33, 0x33, 0x33, 255] : f & 4 ? [0xf2, 0xb8, 0xb8, 255]
        : cost[k] ? costColour(cost[k]) : null;
      if (col) img.data.set(col, 4 * k);
    }
    cg.putImageData(img, 0, 0);
    cache.compressed = { key, img: cv };
  }
  g.drawImage(cache.compressed.img, M.left, M.top);
}

// ---------------------------------------------------------------- units: cells, or metres in the map frame

function unitsMetres() { return $("#units").value === "metres" && Boolean(state.frame); }
function unitName() { return unitsMetres() ? "m" : "cells"; }

/** A length typed in the page's units, in cells. */
function lengthCells(v) { return unitsMetres() ? v / state.frame.resolution : v; }

/** World metres to a grid point, as planners.formats.maps.world_to_grid does. */
function toGrid([wx, wy]) {
  const f = state.frame;
  const [ox, oy, yaw] = [...f.origin, 0, 0, 0];
  const c = Math.cos(yaw || 0), s = Math.sin(yaw || 0), dx = wx - ox, dy = wy - oy;
  return [(c * dx + s * dy) / f.resolution - 0.5, (-s * dx + c * dy) / f.resolution - 0.5];
}

const LENGTH_FIELDS = ["clearance", "goal-tolerance", "start-tolerance", "robot-radius", "cost-inflation"];

/** The units changed: every length field is converted (a rate per unit inversely), the labels follow. */
function unitsChanged(from) {
  const res = state.frame ? state.frame.resolution : 1, to = unitName();
  if (from !== to) {
    const k = to === "m" ? res : 1 / res; // cells -> m multiplies by the resolution
    for (const id of LENGTH_FIELDS) {
      const el = $(`#${id}`);
      if (el.value !== "") el.value = String(Number((Number(el.value) * k).toPrecision(6)));
    }
    const sc = $("#cost-scaling");
    if (sc.value !== "") sc.value = String(Number((Number(sc.value) / k).toPrecision(6)));
  }
  $$(".unit").forEach((el) => { el.textContent = to; });
  $$(".per-unit").forEach((el) => { el.textContent = `per ${to === "m" ? "m" : "cell"}`; });
  $("#units").dataset.shown = to;
}

/** The units selector offers metres only for a map with a frame. */
function unitsForMap() {
  const sel = $("#units"), before = sel.dataset.shown || "cells";
  sel.querySelector("option[value=metres]").disabled = !state.frame;
  if (!state.frame) sel.value = "cells";
  unitsChanged(before === "m" && !state.frame ? "cells" : before);
}

/** A point in cells as the page shows and sends it (metres in the map frame, or cells). */
function shownPoint(pt) {
  if (!pt) return null;
  if (!unitsMetres()) return pt;
  return toWorld(pt).map((v) => Number(v.toFixed(4)));
}

/** A length in cells as text in the page's units (the other in brackets). */
function lengthText(cells, metresValue, digits = 4) {
  if (cells === null || cells === undefined || !Number.isFinite(Number(cells))) return "–";
  const m = Number.isFinite(metresValue) ? metresValue : state.frame ? cells * state.frame.resolution : null;
  if (unitsMetres() && m !== null) return `${m.toFixed(3)} m (${fmt(cells, digits)} cells)`;
  return `${fmt(cells, digits)} cells${m !== null ? ` (${m.toFixed(3)} m)` : ""}`;
}

// ---------------------------------------------------------------- robot, costs and the goal's heading

/** The robot's radius (a disc, DESIGN §1b) in cells; 0 when the field is empty. */
function robotRadiusCells() {
  const v = Number($("#robot-radius").value);
  return Number.isFinite(v) && v > 0 ? lengthCells(v) : 0;
}

function costsOn() { return $("#costs").checked; }

/** The cost model as the request sends it (in the page's units). */
function costModel() {
  return {
    inflation_radius: Number($("#cost-inflation").value),
    cost_scaling_factor: Number($("#cost-scaling").value),
    weight: Number($("#cost-weight").value),
  };
}

/** The cost layer for the current fields, every length in cells (the robot's radius is the disc's, else the clearance). */
function costValues() {
  const c = costModel(), res = unitsMetres() ? state.frame.resolution : 1;
  const r = robotRadiusCells() || lengthCells(Number($("#clearance").value) || 0);
  if (!(c.inflation_radius > 0) || !(c.cost_scaling_factor >= 0)) return null;
  return costLayer(r, c.inflation_radius / res, c.cost_scaling_factor * res);
}

/** The goal's yaw in radians (grid axes), or null when the field is empty. */
function goalYaw() {
  const v = $("#goal-yaw").value.trim();
  return v === "" || !Number.isFinite(Number(v)) ? null : (Number(v) * Math.PI) / 180;
}

/** The robot's outline at the goal (its disc, or the clearance square), and the goal's heading. */
function drawOutline(g, panel) {
  const canvas = $("canvas", panel);
  canvas.dataset.outline = "";
  if (!state.goal) return;
  const s = panel.scale, [a, b] = toCanvas(panel, state.goal), { d, round } = marginNow();
  g.save();
  g.strokeStyle = "#6a1b9a";
  g.lineWidth = 2;
  g.setLineDash([4, 3]);
  if (d > 0) {
    g.beginPath();
    if (round) g.arc(a, b, d * s, 0, 2 * Math.PI);
    else g.rect(a - d * s, b - d * s, 2 * d * s, 2 * d * s);
    g.stroke();
    canvas.dataset.outline = `${round ? "disc" : "square"} ${d}`;
  }
  g.setLineDash([]);
  const yaw = goalYaw();
  if (yaw !== null) arrow(g, a, b, yaw, Math.max(22, 2.5 * d * s), "#000000");
  g.restore();
}

/** An arrow from (a, b) along the grid yaw (y up drawn: the canvas's y is turned over). */
function arrow(g, a, b, yaw, len, colour) {
  const up = yUp() ? -1 : 1, ex = a + len * Math.cos(yaw), ey = b + up * len * Math.sin(yaw);
  const head = Math.max(4, len * 0.35), back = Math.atan2(ey - b, ex - a) + Math.PI;
  g.strokeStyle = colour;
  g.fillStyle = colour;
  g.lineWidth = 1.5;
  g.beginPath();
  g.moveTo(a, b);
  g.lineTo(ex, ey);
  g.stroke();
  g.beginPath();
  g.moveTo(ex, ey);
  g.lineTo(ex + head * Math.cos(back - 0.45), ey + head * Math.sin(back - 0.45));
  g.lineTo(ex + head * Math.cos(back + 0.45), ey + head * Math.sin(back + 0.45));
  g.closePath();
  g.fill();
}

const MAX_HEADINGS = 60;

/** A result's headings (`poses`): a small arrow at its vertices (evenly picked when there are many). */
function drawHeadings(g, panel) {
  const poses = panel.headings, canvas = $("canvas", panel);
  if (!poses || !poses.length) { canvas.dataset.headings = "0"; return; }
  const n = Math.min(MAX_HEADINGS, poses.length);
  const picks = [...new Set(Array.from({ length: n }, (_, i) => Math.round((i * (poses.length - 1)) / Math.max(1, n - 1))))];
  const len = Math.max(10, Math.min(20, panel.scale * 1.5));
  for (const i of picks) {
    const [x, y, yaw] = poses[i];
    const [a, b] = toCanvas(panel, [x, y]);
    arrow(g, a, b, yaw, len, "#0d47a1");
  }
  canvas.dataset.headings = String(picks.length);
  canvas.dataset.lastYaw = String(poses[poses.length - 1][2]);
}

// ---------------------------------------------------------------- edits: block and free cells, saved as a version

// changes: in the order drawn, each {rect: [x0, y0, x1, y1], blocked} or {cells: [[x, y], ...], blocked}
// (PATCH /maps/{id} applies them in that order); drag: the rectangle or stroke being drawn
const edits = { changes: [], drag: null, busy: false };

function editMode() { return $("#edit-mode").checked; }

function editsChanged() {
  const n = edits.changes.length;
  const cells = edits.changes.reduce((k, c) => k + (c.rect ? (c.rect[2] - c.rect[0] + 1) * (c.rect[3] - c.rect[1] + 1) : c.cells.length), 0);
  $("#edit-count").textContent = n ? `${n} unsaved change${n === 1 ? "" : "s"} (${cells} cells): not planned on until saved` : "no unsaved changes";
  $("#edit-count").dataset.changes = String(n);
  $("#edit-save").disabled = edits.busy || !n;
  $("#edit-discard").disabled = edits.busy || !n;
}

/** A pointer went down on a cell in edit mode. */
function editStart(cell) {
  const blocked = $("#edit-action").value === "block", zone = zoneTarget(); // zone: a layer's zone (viewer-zones.js)
  edits.drag = $("#edit-tool").value === "rect" ? { rect: [...cell, ...cell], from: cell, blocked, zone } : { cells: [cell], blocked, last: cell, zone };
  drawAll();
}

function editMove(cell) {
  const dr = edits.drag;
  if (!dr || !cell) return;
  if (dr.rect) {
    dr.rect = [Math.min(dr.from[0], cell[0]), Math.min(dr.from[1], cell[1]), Math.max(dr.from[0], cell[0]), Math.max(dr.from[1], cell[1])];
  } else { // every cell on the way from the last one (a fast stroke skips none)
    const [x0, y0] = dr.last, n = Math.max(Math.abs(cell[0] - x0), Math.abs(cell[1] - y0));
    for (let i = 1; i <= n; i++) {
      const c = [Math.round(x0 + ((cell[0] - x0) * i) / n), Math.round(y0 + ((cell[1] - y0) * i) / n)];
      if (!dr.cells.some((p) => p[0] === c[0] && p[1] === c[1])) dr.cells.push(c);
    }
    dr.last = cell;
  }
  drawAll();
}

function editEnd() {
  const dr = edits.drag;
  edits.drag = null;
  if (!dr) return;
  if (dr.zone) { zoneDragEnded(dr); return; } // an unsaved zone changes no plan until it is saved and ticked
  edits.changes.push(dr.rect ? { rect: dr.rect, blocked: dr.blocked } : { cells: dr.cells, blocked: dr.blocked });
  resultsStale(); // the map drawn is no longer the one planned on
  editsChanged();
  drawAll();
}

function discardEdits() {
  edits.changes = [];
  edits.drag = null;
  editsChanged();
  drawAll();
}

/** The unsaved changes over the map: blocked in dark red, freed in green, the one being drawn outlined. */
function drawEdits(g, panel, v) {
  const all = edits.drag && !edits.drag.zone ? [...edits.changes, edits.drag] : edits.changes;
  const canvas = $("canvas", panel);
  canvas.dataset.edits = String(edits.changes.length);
  if (!all.length) return;
  const up = yUp(), h = state.map.height;
  const box = (x0, y0, x1, y1) => { // cells x0..x1, y0..y1 as one canvas rectangle
    const Y0 = up ? h - 1 - y1 : y0, Y1 = up ? h - 1 - y0 : y1;
    return [v.ox + x0 * v.s, v.oy + Y0 * v.s, Math.max(1, (x1 - x0 + 1) * v.s), Math.max(1, (Y1 - Y0 + 1) * v.s)];
  };
  for (const c of all) {
    g.fillStyle = c.blocked ? "rgba(183, 28, 28, 0.85)" : "rgba(129, 199, 132, 0.9)";
    if (c.rect) g.fillRect(...box(...c.rect));
    else for (const [x, y] of c.cells) g.fillRect(...box(x, y, x, y));
  }
  if (edits.drag && edits.drag.rect && !edits.drag.zone) {
    g.strokeStyle = "#000000";
    g.lineWidth = 1;
    g.strokeRect(...box(...edits.drag.rect));
  }
}

/** PATCH /maps/{id} with the changes; the viewer moves to the new version (its results cleared). */
async function saveVersion() {
  if (edits.busy || !edits.changes.length || !state.map) return;
  const body = JSON.stringify({ units: "cells", changes: edits.changes.map(({ rect, cells, blocked }) => (rect ? { rect, blocked } : { cells, blocked })) });
  const patch = (id) => api(`/maps/${id}`, { method: "PATCH", headers: { "Content-Type": "application/json" }, body });
  edits.busy = true;
  editsChanged();
  const info = $("#version-info");
  info.textContent = "saving…";
  try {
    let out;
    try {
      out = await patch(state.map.id);
    } catch (err) { // a map the service does not store (sent inline): store it first, then change it
      if (err.status !== 404) throw err;
      const stored = await api("/maps", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ grid: state.map.grid }) });
      out = await patch(stored.id);
    }
    edits.changes = [];
    const keep = { start: state.start, goal: state.goal };
    await loadMap(out.id, null, out, keep);
    setStatus(`saved as version ${out.id.slice(0, 12)}… (${out.change ? `${out.change.effect.blocked} cells blocked, ${out.change.effect.freed} freed` : "no change"})`);
  } catch (err) {
    info.textContent = `not saved: ${err.status === 401 ? `${err.message}: enter an API key at the top` : err.message}`;
    info.className = "error";
  } finally {
    edits.busy = false;
    editsChanged();
  }
}

/** The map's lineage as the page shows it: its id, and its parent with a way back. */
function showVersion() {
  const m = state.map, info = $("#version-info");
  info.className = "";
  info.replaceChildren();
  info.dataset.mapId = m.id;
  info.dataset.parent = m.parent || "";
  info.append(`map ${m.id.slice(0, 12)}…`);
  if (m.parent) {
    const eff = m.change && m.change.effect;
    info.append(` · a version of `);
    const back = document.createElement("a");
    back.id = "version-parent";
    back.href = `#map=${m.parent}`;
    back.textContent = `${m.parent.slice(0, 12)}…`;
    back.title = "back to the map this version was made from";
    back.addEventListener("click", (e) => {
      e.preventDefault();
      loadMap(m.parent, null, null, { start: state.start, goal: state.goal }).catch((err) => setStatus(err.message, true));
    });
    info.append(back);
    if (eff) info.append(` (${eff.blocked} cells blocked, ${eff.freed} freed)`);
  }
}

function installMapTool() {
  $("#zoom-in").addEventListener("click", () => zoomCentre(1.5));
  $("#zoom-out").addEventListener("click", () => zoomCentre(1 / 1.5));
  $("#zoom-fit").addEventListener("click", () => { fitView(); viewChanged(); });
  $("#pan-mode").addEventListener("change", () => { view.pan = $("#pan-mode").checked; });
  const others = ["fleet-mode", "mapf-mode"];
  $("#edit-mode").addEventListener("change", () => {
    if (editMode()) others.forEach((id) => { $(`#${id}`).checked = false; });
    $("#hint").textContent = editMode()
      ? (zoneTarget() ? "Draw a zone: drag a rectangle, paint cells, or click a polygon's vertices; “Save as layer” stores it over the map."
        : "Draw: drag a rectangle (or paint cells) to block or free them; “Save as version” stores the changed map as a new version.")
      : "Click the map to set the start, then the goal; drag a marker to move it; or type x and y above.";
  });
  others.forEach((id) => $(`#${id}`).addEventListener("change", () => { if ($(`#${id}`).checked) $("#edit-mode").checked = false; }));
  $("#edit-save").addEventListener("click", saveVersion);
  $("#edit-discard").addEventListener("click", discardEdits);
  editsChanged();
  $("#units").addEventListener("change", () => {
    const before = $("#units").dataset.shown || "cells";
    unitsChanged(before);
    resultsStale();
    clearFleetResult();
    showPoints();
    drawAll();
  });
  $("#robot-radius").addEventListener("change", () => {
    const disc = robotRadiusCells() > 0; // a disc or the square clearance: the API takes one of them
    $("#clearance").disabled = disc;
    if (disc) $("#clearance").value = "0";
  });
  $("#costs").addEventListener("change", () => { $("#cost-fields").hidden = !costsOn(); });
  // for tests and the console: the view, and the cell under a canvas pixel of a panel
  window.gridplanView = {
    view: () => ({ ...view }),
    cellAt: (panelIndex, px, py) => toCell($(`#panel-${panelIndex}`), px, py),
  };
}
