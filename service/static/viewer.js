// gridplan viewer: no framework, no CDN; talks to the service's own JSON API.
"use strict";

const LABELS = { mga: "MGA*", mpso: "MPSO*", astar: "A*", thetastar: "Theta*", exact: "Exact", hybrid: "Hybrid-A*" };
const ABOUT = {
  mga: "Modified genetic algorithm (the paper's §3): a population of paths improved by crossover and regeneration.",
  mpso: "Modified particle swarm (the paper's §4): a swarm steps toward the goal; the best particle grows the path.",
  astar: "A* on the 8-connected grid: the shortest path through cell centres and diagonals (not any-angle).",
  thetastar: "Theta*: any-angle A* with line-of-sight shortcuts; near-optimal and fast.",
  exact: "The exact any-angle optimum (visibility graph): the reference for every ratio.",
  hybrid: "Hybrid-A* for a vehicle that cannot turn on the spot: a turning radius, a round footprint, start and goal headings.",
};
const FOOTPRINTS = 8; // outlines of the vehicle drawn along a hybrid path
const VARIANT_ABOUT = {
  enhanced: "enhanced: the paper's method with its gaps filled and a final refinement (docs/algorithms.md)",
  paper: "paper: the method as the paper writes it, no additions",
};
const ITERATIVE = new Set(["mga", "mpso"]);
const COLOURS = { free: "#ffffff", blocked: "#333333", margin: "#f2b8b8", path: "#1565c0", start: "#1b5e20", goal: "#ffb300" };
const M = { left: 40, top: 8, right: 10, bottom: 44 }; // canvas margins for the axes and the scale bar

const state = {
  map: null, preset: null, start: null, goal: null, algorithms: [], next: "start",
  frame: null, image: null, optimum: null, planning: false, panels: 0,
};
const $ = (sel, root = document) => root.querySelector(sel);
const $$ = (sel, root = document) => [...root.querySelectorAll(sel)];

function setStatus(text, isError = false) {
  const el = $("#status");
  el.textContent = text;
  el.className = isError ? "error" : "";
}

/** A problem+json body (or anything else) as one readable sentence, never an object's repr. */
function problemText(body, status) {
  if (body && typeof body === "object") {
    const detail = typeof body.detail === "string" ? body.detail : body.title || `HTTP ${status}`;
    return body.code ? `${detail} (${body.code})` : detail;
  }
  return typeof body === "string" && body && body.length < 300 ? body : `HTTP ${status}`;
}

class ApiError extends Error {
  constructor(status, body) {
    super(problemText(body, status));
    this.status = status;
    this.body = body;
  }
}

// The API key (GRIDPLAN_AUTH): kept in this browser's localStorage, sent as a Bearer header.
const KEY_STORE = "gridplan.apiKey";

function apiKey() {
  try { return localStorage.getItem(KEY_STORE) || ""; } catch { return ""; }
}

function withKey(options) {
  const key = apiKey();
  if (!key) return options;
  return { ...options, headers: { ...(options.headers || {}), Authorization: `Bearer ${key}` } };
}

/** A small "API key" field in the header; a new key reloads the page with it. */
function installKeyField() {
  const label = document.createElement("label");
  label.id = "api-key-label";
  label.title = "Only needed when the service asks for one (401 unauthorized); kept in this browser";
  label.textContent = "API key ";
  const input = document.createElement("input");
  input.id = "api-key";
  input.type = "password";
  input.autocomplete = "off";
  input.size = 24;
  input.value = apiKey();
  input.addEventListener("change", () => {
    try { localStorage.setItem(KEY_STORE, input.value.trim()); } catch { /* private mode: this page only */ }
    location.reload();
  });
  label.append(input);
  $("header").append(label);
}

async function api(path, options = {}) {
  const resp = await fetch(path, withKey(options));
  const type = resp.headers.get("content-type") || "";
  const body = type.includes("json") ? await resp.json() : await resp.text();
  if (!resp.ok) throw new ApiError(resp.status, body);
  return body;
}

// ---------------------------------------------------------------- geometry of the drawing

function yUp() { return $("#y-up").checked; }

function cellSize(panel) {
  const m = state.map;
  const room = Math.max(120, Math.min(640, (panel.clientWidth || 560) - 20) - M.left - M.right);
  return Math.max(0.05, Math.min(24, room / m.width, 560 / m.height));
}

/** Grid point to canvas pixel (the centre of a cell for integers), through the view (zoom, pan). */
function toCanvas(panel, [x, y]) {
  const v = panel.view || viewOf(panel), h = state.map.height;
  const yy = yUp() ? h - 1 - y : y;
  return [v.ox + (x + 0.5) * v.s, v.oy + (yy + 0.5) * v.s];
}

/** Canvas pixel to the cell under it, or null outside the map or outside the map's area on the canvas. */
function toCell(panel, px, py) {
  const v = panel.view || viewOf(panel), m = state.map;
  if (px < M.left || py < M.top || px >= M.left + v.W || py >= M.top + v.H) return null;
  const x = Math.floor((px - v.ox) / v.s);
  let y = Math.floor((py - v.oy) / v.s);
  if (yUp()) y = m.height - 1 - y;
  return x >= 0 && y >= 0 && x < m.width && y < m.height ? [x, y] : null;
}

/** Cell (grid point) to world metres, as planners.formats.grid_to_world does. */
function toWorld([x, y]) {
  const f = state.frame;
  if (!f) return null;
  const [ox, oy, yaw] = [...f.origin, 0, 0, 0];
  const px = (x + 0.5) * f.resolution, py = (y + 0.5) * f.resolution;
  const c = Math.cos(yaw || 0), s = Math.sin(yaw || 0);
  return [ox + c * px - s * py, oy + s * px + c * py];
}

function niceStep(span, target) {
  if (!(span > 0)) return 1;
  const raw = span / target, mag = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((k) => k * mag).find((v) => v >= raw);
}

const blocked = ([x, y]) => Boolean(state.map.grid[y] && state.map.grid[y][x]);
const fmt = (v, digits = 4) => (v === null || v === undefined || !Number.isFinite(Number(v)) ? "–" : Number(v).toFixed(digits));

// ---------------------------------------------------------------- drawing

/** The obstacles as an image, one pixel a cell (row 0 on top), drawn scaled without smoothing. */
function mapImage() {
  const m = state.map;
  const c = document.createElement("canvas");
  c.width = m.width;
  c.height = m.height;
  const g = c.getContext("2d");
  const img = g.createImageData(m.width, m.height);
  m.grid.forEach((row, y) => row.forEach((v, x) => {
    const i = 4 * (y * m.width + x); // blocked: opaque dark grey; free: transparent (the margin shows through)
    img.data[i] = img.data[i + 1] = img.data[i + 2] = 0x33;
    img.data[i + 3] = v ? 255 : 0;
  }));
  g.putImageData(img, 0, 0);
  return c;
}

function drawMarker(g, kind, [a, b], r) {
  g.lineWidth = kind === "start" ? 2 : 1.5;
  g.beginPath();
  if (kind === "start") g.arc(a, b, r, 0, 2 * Math.PI);
  else { const d = r * 1.25; g.moveTo(a, b - d); g.lineTo(a + d, b); g.lineTo(a, b + d); g.lineTo(a - d, b); g.closePath(); }
  g.fillStyle = COLOURS[kind];
  g.strokeStyle = kind === "start" ? "#ffffff" : "#000000";
  g.fill();
  g.stroke();
}

function draw(panel) {
  const m = state.map;
  const canvas = $("canvas", panel);
  if (!m) return;
  panel.view = null;
  const v = viewOf(panel);
  panel.view = v; // one transform for the whole drawing and the picking until the next draw
  const s = v.s;
  panel.scale = s;
  const mw = v.W, mh = v.H; // the map's area on the canvas (the whole map at zoom 1)
  canvas.width = Math.ceil(M.left + mw + M.right);
  canvas.height = Math.ceil(M.top + mh + M.bottom);
  // a cell (x, y) is drawn centred at (left + (x + 0.5) scale, top + (row + 0.5) scale), row = y (or h - 1 - y, y up)
  Object.assign(canvas.dataset, { left: v.ox, top: v.oy, scale: s, yUp: yUp() ? "1" : "0", zoom: v.zoom, mapW: mw, mapH: mh });
  const g = canvas.getContext("2d");
  g.fillStyle = "#ffffff";
  g.fillRect(0, 0, canvas.width, canvas.height);
  g.save();
  g.beginPath();
  g.rect(M.left, M.top, mw, mh);
  g.clip(); // everything of the map stays in its area, at any zoom
  drawLayers(g, panel, v);
  drawZones(g, panel, v); // the map's layers (viewer-zones.js), under the path
  const path = panel.path;
  if (path && path.length > 1) {
    const width = Math.min(6, Math.max(3, s / 4));
    for (const [colour, w] of [["#ffffff", width + 2], [COLOURS.path, width]]) {
      g.strokeStyle = colour;
      g.lineWidth = w;
      g.lineJoin = "round";
      g.beginPath();
      path.forEach((p, i) => { const [a, b] = toCanvas(panel, p); if (i) g.lineTo(a, b); else g.moveTo(a, b); });
      g.stroke();
    }
  }
  drawVehicle(g, panel);
  drawHeadings(g, panel);
  drawOutline(g, panel);
  const r = Math.min(11, Math.max(6, s * 0.45));
  if (state.start) drawMarker(g, "start", toCanvas(panel, state.start), r);
  if (state.goal) drawMarker(g, "goal", toCanvas(panel, state.goal), r);
  drawFleet(g, panel);
  drawMapf(g, panel);
  g.restore();
  g.strokeStyle = "#888";
  g.lineWidth = 1;
  g.strokeRect(M.left - 0.5, M.top - 0.5, mw + 1, mh + 1);
  drawAxes(g, panel, mw, mh);
  canvas.dataset.pathPoints = path ? String(path.length) : "0";
}

function drawAxes(g, panel, mw, mh) {
  const m = state.map, s = panel.scale, v = panel.view;
  g.fillStyle = "#222";
  g.strokeStyle = "#222";
  g.font = "11px sans-serif";
  const bottom = M.top + mh;
  const r = visibleCells(v); // ticks for the cells in view only (x, and rows: y or h - 1 - y)
  const sx = Math.max(1, niceStep((r.x1 - r.x0 + 1), 6), niceStep(36 / s, 1));
  g.textAlign = "center";
  for (let k = Math.ceil(r.x0 / sx) * sx; k <= r.x1; k += sx) {
    const [a] = toCanvas(panel, [k, 0]);
    g.beginPath(); g.moveTo(a, bottom); g.lineTo(a, bottom + 4); g.stroke();
    g.fillText(String(k), a, bottom + 14);
  }
  const sy = Math.max(1, niceStep((r.y1 - r.y0 + 1), 6), niceStep(24 / s, 1));
  const ys = yUp() ? [m.height - 1 - r.y1, m.height - 1 - r.y0] : [r.y0, r.y1];
  g.textAlign = "right";
  for (let k = Math.ceil(ys[0] / sy) * sy; k <= ys[1]; k += sy) {
    const [, b] = toCanvas(panel, [0, k]);
    g.beginPath(); g.moveTo(M.left - 4, b); g.lineTo(M.left, b); g.stroke();
    g.fillText(String(k), M.left - 6, b + 4);
  }
  g.textAlign = "left";
  g.fillText(`x, y in cells${yUp() ? " (y up)" : " (y down)"}`, M.left, bottom + 27);
  // scale bar: about 80 px, in cells and, with a frame, metres
  const cells = Math.max(1, niceStep(80 / s, 1));
  const len = cells * s, x0 = M.left + mw - len, y0 = bottom + 34;
  g.fillRect(x0, y0, len, 5);
  let label = `${cells} cell${cells === 1 ? "" : "s"}`;
  if (state.frame) label += ` = ${Number((cells * state.frame.resolution).toPrecision(4))} m`;
  g.textAlign = "right";
  g.fillText(label, x0 - 6, y0 + 6);
  panel.querySelector("canvas").dataset.scaleCells = String(cells);
}

function drawAll() { $$(".panel").forEach(draw); }

// ---------------------------------------------------------------- start and goal

/** Start and goal in their fields, in the page's units (metres in the map frame, or cells). */
function showPoints() {
  for (const [key, pt] of [["start", state.start], ["goal", state.goal]]) {
    const shown = shownPoint(pt);
    $(`#${key}-x`).value = shown ? shown[0] : "";
    $(`#${key}-y`).value = shown ? shown[1] : "";
  }
}

/** Every panel's result belongs to the inputs it was planned with: any change of them clears it. */
function resultsStale() {
  state.optimum = null;
  state.gen = (state.gen || 0) + 1; // answers of plans sent before this are dropped when they come
  $$(".panel").forEach(clearPanel);
}

function pointsChanged() {
  resultsStale();
  showPoints();
  drawAll();
}

/** Set start or goal; a blocked or outside cell is refused and said so at once. */
function setPoint(which, pt) {
  const m = state.map;
  if (!m) return false;
  if (!pt || pt.some((v) => !Number.isFinite(v)) || pt[0] < 0 || pt[1] < 0 || pt[0] > m.width - 1 || pt[1] > m.height - 1) {
    setStatus(`${which} must lie on the map: x in 0–${m.width - 1}, y in 0–${m.height - 1} (cells)`, true);
    return false;
  }
  const cell = [Math.round(pt[0]), Math.round(pt[1])];
  if (blocked(cell)) {
    setStatus(`cell (${cell[0]}, ${cell[1]}) is blocked: the ${which} must be on a free cell`, true);
    return false;
  }
  state[which] = pt;
  pointsChanged();
  setStatus(`start ${JSON.stringify(state.start)}, goal ${JSON.stringify(state.goal)}`);
  return true;
}

function onTyped(which) {
  const x = $(`#${which}-x`).value, y = $(`#${which}-y`).value;
  if (x === "" || y === "") return;
  const pt = unitsMetres() ? toGrid([Number(x), Number(y)]) : [Number(x), Number(y)];
  setPoint(which, pt); // a refused value stays in the field, to be fixed
}

function eventPoint(panel, event) {
  const rect = event.target.getBoundingClientRect();
  const canvas = $("canvas", panel);
  const kx = canvas.width / rect.width, ky = canvas.height / rect.height; // CSS may shrink the canvas
  return [(event.clientX - rect.left) * kx, (event.clientY - rect.top) * ky];
}

function near(panel, pt, px, py) {
  if (!pt) return false;
  const [a, b] = toCanvas(panel, pt);
  return Math.hypot(a - px, b - py) <= Math.max(10, panel.scale * 0.6);
}

/** The canvas's pointer: clicks place points (or stops, agents, edits); a marker drags (the goal
 * with Shift: its heading); the wheel, pinch and the +/− buttons zoom; the middle button, Alt-drag
 * or the pan mode (one finger on a phone) pan. Every pick is the cell under the pointer. */
function attachCanvas(panel) {
  const canvas = $("canvas", panel);
  let drag = null, moved = false, pan = null, aim = false, pinch = null, gesture = false;
  const touches = new Map(); // pointer id -> canvas pixel, for a pinch
  const fingers = () => { const [p, q] = [...touches.values()]; return { dist: Math.hypot(p[0] - q[0], p[1] - q[1]), mid: [(p[0] + q[0]) / 2, (p[1] + q[1]) / 2] }; };
  canvas.addEventListener("wheel", (e) => {
    if (!state.map) return;
    e.preventDefault();
    const [px, py] = eventPoint(panel, e);
    const lines = e.deltaMode === 1 ? 33 : e.deltaMode === 2 ? 400 : 1; // lines or pages to pixels
    zoomAt(panel, px, py, Math.pow(1.2, (-e.deltaY * lines) / 100));
  }, { passive: false });
  canvas.addEventListener("mousedown", (e) => { if (e.button === 1) e.preventDefault(); }); // no autoscroll
  canvas.addEventListener("pointerdown", (e) => {
    if (!state.map) return;
    const [px, py] = eventPoint(panel, e);
    if (e.pointerType === "touch") touches.set(e.pointerId, [px, py]);
    if (touches.size >= 2) { // a second finger: a pinch, whatever the first one was doing
      pinch = fingers();
      gesture = true;
      drag = pan = null;
      edits.drag = null;
      aim = false;
      return;
    }
    gesture = false;
    canvas.setPointerCapture(e.pointerId);
    showCursor(toCell(panel, px, py)); // a tap on a phone names its cell too
    if (e.button === 1 || (e.button === 0 && (e.altKey || view.pan))) { pan = [px, py]; e.preventDefault(); return; }
    if (e.button !== 0) return;
    if (editMode()) {
      const cell = toCell(panel, px, py);
      if (cell && zoneTarget() && $("#edit-tool").value === "polygon") polygonClick(panel, px, py);
      else if (cell) editStart(cell);
      return;
    }
    drag = fleetMode() || mapfMode() ? null : near(panel, state.goal, px, py) ? "goal" : near(panel, state.start, px, py) ? "start" : null;
    aim = drag === "goal" && e.shiftKey;
    moved = false;
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!state.map) return;
    const [px, py] = eventPoint(panel, e);
    if (touches.has(e.pointerId)) touches.set(e.pointerId, [px, py]);
    if (pinch) {
      if (touches.size < 2) return;
      const now = fingers();
      if (pinch.dist > 0) zoomAt(panel, pinch.mid[0], pinch.mid[1], now.dist / pinch.dist, true);
      panBy(panel, now.mid[0] - pinch.mid[0], now.mid[1] - pinch.mid[1], true);
      pinch = now;
      viewChanged();
      return;
    }
    const cell = toCell(panel, px, py);
    showCursor(cell);
    if (pan) { panBy(panel, px - pan[0], py - pan[1]); pan = [px, py]; return; }
    if (gesture) return;
    if (edits.drag) { editMove(cell); return; }
    if (aim) { // Shift-drag from the goal: its heading points at the pointer
      const [a, b] = toCanvas(panel, state.goal), dx = px - a, dy = py - b;
      if (Math.hypot(dx, dy) < 4) return;
      const yaw = Math.atan2(yUp() ? -dy : dy, dx);
      $("#goal-yaw").value = String(Number(((yaw * 180) / Math.PI).toFixed(2)));
      if (!moved) resultsStale();
      moved = true;
      drawAll();
      return;
    }
    if (drag && cell && !blocked(cell)) {
      if (!moved) resultsStale(); // the old paths and numbers go as soon as a marker moves
      moved = true;
      state[drag] = cell;
      showPoints();
      drawAll();
    }
  });
  canvas.addEventListener("pointerleave", (e) => { if (e.pointerType === "mouse") showCursor(null); }); // a finger's tap stays named
  canvas.addEventListener("pointercancel", (e) => {
    touches.delete(e.pointerId);
    pinch = pan = drag = null;
    edits.drag = null;
    drawAll();
  });
  canvas.addEventListener("pointerup", (e) => {
    if (!state.map) return;
    const [px, py] = eventPoint(panel, e);
    touches.delete(e.pointerId);
    if (pinch || gesture) { if (touches.size < 2) pinch = null; return; } // the rest of a pinch places nothing
    if (pan) { pan = null; return; }
    const cell = toCell(panel, px, py);
    if (edits.drag) { editMove(cell); editEnd(); return; }
    if (aim) {
      aim = false;
      if (moved) { drag = null; setStatus(`goal heading ${$("#goal-yaw").value}°`); return; }
    }
    if (drag) {
      const which = drag;
      drag = null;
      if (moved) { if (!cell || !setPoint(which, cell)) pointsChanged(); return; } // dropped on a blocked cell: it stays at the last free one
    }
    if (!cell || editMode()) return;
    if (fleetMode()) { toggleStop(panel, px, py, cell); return; }
    if (mapfMode()) { toggleAgent(panel, px, py, cell); return; }
    if (setPoint(state.next, cell)) state.next = state.next === "start" ? "goal" : "start";
  });
}

function showCursor(cell) {
  const el = $("#cursor");
  if (!cell) { el.textContent = "cursor: –"; return; }
  const w = toWorld(cell);
  const world = w ? `world (${w[0].toFixed(3)} m, ${w[1].toFixed(3)} m)` : "world: no frame";
  el.textContent = `cursor: cell (${cell[0]}, ${cell[1]})${blocked(cell) ? " blocked" : ""} · ${world}`;
  el.dataset.cell = cell.join(",");
}

// ---------------------------------------------------------------- panels

function paramInputs(info) {
  const props = (info && info.params && info.params.properties) || {};
  return Object.entries(props).map(([name, p]) => {
    const tip = `${p.description || name}${p.minimum !== undefined ? ` (${p.minimum} to ${p.maximum})` : ""}, default ${p.default}`;
    const input = p.type === "boolean"
      ? `<select data-param="${name}" data-type="boolean"><option value="">default (${p.default})</option><option>true</option><option>false</option></select>`
      : `<input data-param="${name}" data-type="${p.type}" type="number" step="any" placeholder="${p.default}">`;
    return `<label title="${tip.replace(/"/g, "&quot;")}">${name} ${input}</label>`;
  }).join("");
}

function readParams(panel) {
  const out = {};
  for (const el of $$("[data-param]", panel)) {
    if (el.value === "") continue;
    out[el.dataset.param] = el.dataset.type === "boolean" ? el.value === "true"
      : el.dataset.type === "integer" ? parseInt(el.value, 10) : Number(el.value);
  }
  return out;
}

function makePanel(algorithm) {
  const index = state.panels++;
  const panel = document.createElement("section");
  panel.className = "panel";
  panel.id = `panel-${index}`;
  panel.setAttribute("aria-label", `planner ${index + 1}`);
  const options = state.algorithms.filter((a) => a.available)
    .map((a) => `<option value="${a.name}" title="${ABOUT[a.name] || ""}">${LABELS[a.name] || a.name}</option>`).join("");
  panel.innerHTML = `
    <div class="head">
      <label>Algorithm <select class="algorithm">${options}</select></label>
      <label class="variant-label">Variant <select class="variant"></select></label>
      <span class="spinner" role="progressbar" aria-label="planning" hidden></span>
      <button type="button" class="cancel" title="Cancel this planner's job" hidden>Cancel</button>
      <button type="button" class="remove" title="Remove this panel" aria-label="remove planner ${index + 1}">✕</button>
    </div>
    <fieldset class="vehicle" hidden><legend>Vehicle (cells, degrees)</legend>
      <label title="dubins: forward only; reeds_shepp: also in reverse">Model <select class="model">
        <option value="reeds_shepp">Reeds–Shepp</option><option value="dubins">Dubins</option></select></label>
      <label title="the vehicle's minimum turning radius, cells">Turning radius <input class="turning-radius" type="number" min="0.1" step="0.1" value="2"></label>
      <label title="the vehicle is a disc of this radius, cells">Robot radius <input class="robot-radius" type="number" min="0.05" step="0.05" value="0.4"></label>
      <label title="where the vehicle faces at the start (counter-clockwise from +x)">Start yaw ° <input class="start-yaw" type="number" step="15" value="0"></label>
      <label title="where it must face at the goal; empty: any heading">Goal yaw ° <input class="goal-yaw" type="number" step="15" value=""></label>
    </fieldset>
    <details class="params"><summary>Parameters</summary><div class="param-list"></div></details>
    <canvas width="10" height="10" aria-label="map with start, goal and path"></canvas>
    <div class="error" role="alert" hidden></div>
    <p class="layers-cut" role="alert" hidden></p>
    <dl>
      <dt>length</dt><dd class="length">–</dd>
      <dt>exact optimum</dt><dd class="optimum">–</dd>
      <dt>ratio to optimum</dt><dd class="ratio">–</dd>
      <dt title="With costs: the integral of 1 + weight·cost/252 along the path (DESIGN §1c)">cost</dt><dd class="cost">–</dd>
      <dt title="The smallest distance from the path to a blocked cell">min clearance</dt><dd class="min-clearance">–</dd>
      <dt>status</dt><dd class="job-status">–</dd>
      <dt>iterations</dt><dd class="iterations">–</dd>
      <dt>planning time</dt><dd class="planning">–</dd>
      <dt>total time</dt><dd class="total">–</dd>
      <dt>job</dt><dd class="job-id">–</dd>
      <dt>seed</dt><dd class="seed">–</dd>
    </dl>
    <p class="job-links" hidden><a class="picture" href="#">picture (SVG)</a></p>
    <img class="convergence" alt="convergence plot: best path length (cells) per iteration" hidden>
    <p class="no-plot" hidden></p>`;
  const algoSel = $(".algorithm", panel);
  algoSel.value = algorithm;
  const refill = () => {
    const info = state.algorithms.find((a) => a.name === algoSel.value);
    const variants = info ? info.variants.filter((v) => v) : [];
    $(".variant", panel).innerHTML = variants
      .map((v) => `<option value="${v}" title="${VARIANT_ABOUT[v] || v}">${v}</option>`).join("");
    $(".variant-label", panel).hidden = variants.length === 0;
    if (info && info.default_variant) $(".variant", panel).value = info.default_variant;
    $(".param-list", panel).innerHTML = paramInputs(info);
    algoSel.title = ABOUT[algoSel.value] || "";
    $(".vehicle", panel).hidden = algoSel.value !== "hybrid";
    $(".variant", panel).title = VARIANT_ABOUT[$(".variant", panel).value] || "";
  };
  algoSel.addEventListener("change", () => { refill(); clearPanel(panel); draw(panel); });
  // its variant, parameters or vehicle changed: its result no longer matches them
  panel.addEventListener("change", (e) => {
    if (e.target.closest(".variant-label, .params, .vehicle")) { clearPanel(panel); draw(panel); }
  });
  $(".variant", panel).addEventListener("change", (e) => { e.target.title = VARIANT_ABOUT[e.target.value] || ""; });
  $(".remove", panel).addEventListener("click", () => { if ($$(".panel").length > 1) panel.remove(); });
  refill();
  attachCanvas(panel);
  return panel;
}

function clearPanel(panel) {
  panel.path = null;
  panel.poses = null;
  panel.gen = (panel.gen || 0) + 1;
  panel.length = null;
  panel.headings = null;
  for (const k of ["length", "optimum", "ratio", "cost", "min-clearance", "job-status", "iterations", "planning", "total", "job-id", "seed"]) $(`.${k}`, panel).textContent = "–";
  const links = $(".job-links", panel);
  links.hidden = true;
  const pic = $(".picture", links);
  if (pic.href.startsWith("blob:")) URL.revokeObjectURL(pic.href);
  pic.href = "#";
  const err = $(".error", panel);
  err.hidden = true;
  err.textContent = "";
  const cut = $(".layers-cut", panel);
  cut.hidden = true;
  cut.textContent = "";
  cut.dataset.layers = "";
  const img = $(".convergence", panel);
  img.hidden = true;
  img.removeAttribute("src");
  $(".no-plot", panel).hidden = true;
}

function showError(panel, text) {
  const err = $(".error", panel);
  err.textContent = text;
  err.hidden = false;
}

function metres(cells) {
  return state.frame && Number.isFinite(cells) ? ` (${(cells * state.frame.resolution).toFixed(3)} m)` : "";
}

function showOptimum(panel) {
  const opt = state.optimum;
  $(".optimum", panel).textContent = opt === undefined ? "computing…" : opt === null ? "–" : lengthText(opt);
  const len = panel.length;
  $(".ratio", panel).textContent = opt && len ? `${(len / opt).toFixed(4)} ×` : "–";
}

// ---------------------------------------------------------------- planning

async function waitForJob(job) {
  const terminal = new Set(["succeeded", "failed", "cancelled"]);
  while (!terminal.has(job.status)) {
    await new Promise((r) => setTimeout(r, 400));
    job = await api(`/jobs/${job.id}`);
  }
  return job;
}

async function postJob(path, body) {
  const job = await api(`${path}?wait=60`, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  return waitForJob(job);
}

/** Run a plan; with a ``panel`` its state is live there (queued, running, seconds so far) and
 * its Cancel button cancels the job. */
async function runJob(body, panel = null) {
  try {
    if (!panel) return { job: await postJob("/plan", body) };
    const t0 = performance.now();
    let job = await api("/plan?wait=0.2", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    const cancel = $(".cancel", panel);
    cancel.onclick = () => {
      cancel.disabled = true;
      api(`/jobs/${job.id}`, { method: "DELETE" }).catch(() => {});
    };
    const terminal = new Set(["succeeded", "failed", "cancelled"]);
    cancel.disabled = false;
    cancel.hidden = terminal.has(job.status);
    try {
      while (!terminal.has(job.status)) {
        $(".job-id", panel).textContent = job.id;
        $(".job-status", panel).textContent = `${job.status} · ${((performance.now() - t0) / 1000).toFixed(1)} s`;
        await new Promise((r) => setTimeout(r, 250));
        job = await api(`/jobs/${job.id}`);
      }
    } finally {
      cancel.hidden = true;
    }
    return { job };
  } catch (err) {
    const jobId = err.body && err.body.job_id;
    return { error: err.message, jobId, code: err.body && err.body.code, details: err.body && err.body.details };
  }
}

/** The deadline field, within what the service takes (0.1–60 s); 10 s when empty. */
function timeoutS() {
  const v = Number($("#timeout").value);
  return Number.isFinite(v) && v > 0 ? Math.min(60, Math.max(0.1, v)) : 10;
}

/** The map as requests name it: with the ticked layers (of `kinds`, when given) its id and their ids;
 * else a preset by its name (so jobs, pictures and plots know it), or the id. */
function mapRef(kinds = null) {
  const layers = usedLayerIds(kinds);
  if (layers.length) return { id: state.map.id, layers };
  const p = state.preset;
  return p && p.map_id === state.map.id ? { preset: p.name } : { id: state.map.id };
}

/** A point of the request: [x, y] in its units, with the goal's yaw (radians) when given. */
function requestPoint(pt, yaw = null) {
  const p = unitsMetres() ? toWorld(pt) : [...pt];
  if (yaw === null) return p;
  const originYaw = unitsMetres() ? (state.frame.origin[2] || 0) : 0; // in metres the yaw is the map frame's
  return [...p, yaw + originYaw];
}

/** The request's units and the lengths of its fields as typed (the API converts metres itself). */
function unitsAndRobot(algorithm) {
  const out = {};
  if (unitsMetres()) out.units = "metres";
  const radius = Number($("#robot-radius").value);
  if (radius > 0 && algorithm !== "hybrid") out.robot_radius = radius; // a disc instead of the clearance square
  else if (algorithm !== "hybrid") out.clearance = Number($("#clearance").value) || 0;
  for (const [field, key] of [["goal-tolerance", "goal_tolerance"], ["start-tolerance", "start_tolerance"]]) {
    const v = Number($(`#${field}`).value);
    if (v > 0) out[key] = v; // only when set: the API refuses tolerances with robot_radius
  }
  if (costsOn()) out.cost = costModel();
  return out;
}

function requestBody(algorithm, variant, params, panel) {
  if (algorithm === "hybrid") return hybridBody(params, panel);
  return {
    map: mapRef(), start: requestPoint(state.start), goal: requestPoint(state.goal, goalYaw()),
    algorithm, variant, params, ...unitsAndRobot(algorithm), timeout_s: timeoutS(),
  };
}

/** A hybrid request: the vehicle from the panel's fields, the yaws in radians (an empty goal yaw: any). */
function hybridBody(params, panel) {
  const rad = (v) => (Number(v) * Math.PI) / 180;
  const goalYaw = $(".goal-yaw", panel).value.trim() || $("#goal-yaw").value.trim(); // its own, else the page's
  return {
    map: mapRef(), algorithm: "hybrid", params,
    start: [...state.start, rad($(".start-yaw", panel).value || 0)],
    goal: goalYaw === "" ? state.goal : [...state.goal, rad(goalYaw)],
    kinematics: { model: $(".model", panel).value, min_turning_radius: Number($(".turning-radius", panel).value) },
    robot_radius: Number($(".robot-radius", panel).value), timeout_s: timeoutS(),
  };
}

/** A hybrid path's vehicle: its disc at a few poses along the path, each with its heading. */
function drawVehicle(g, panel) {
  const poses = panel.poses, s = panel.scale;
  if (!poses || poses.length < 2 || !panel.robotRadius) { $("canvas", panel).dataset.footprints = "0"; return; }
  const n = Math.min(FOOTPRINTS, poses.length);
  const picks = [...new Set(Array.from({ length: n }, (_, i) => Math.round((i * (poses.length - 1)) / Math.max(1, n - 1))))];
  const up = yUp() ? -1 : 1; // canvas y grows down; a map drawn y-up flips the headings
  g.save();
  g.strokeStyle = "#6a1b9a";
  g.fillStyle = "rgba(106, 27, 154, 0.12)";
  g.lineWidth = 1.5;
  for (const i of picks) {
    const [x, y, yaw] = poses[i];
    const [a, b] = toCanvas(panel, [x, y]);
    const r = panel.robotRadius * s, arrow = Math.max(1.8 * r, 16);
    g.beginPath();
    g.arc(a, b, r, 0, 2 * Math.PI);
    g.fill();
    g.stroke();
    g.beginPath();
    g.moveTo(a, b);
    g.lineTo(a + arrow * Math.cos(yaw), b + up * arrow * Math.sin(yaw));
    g.stroke();
  }
  g.restore();
  Object.assign($("canvas", panel).dataset, { footprints: String(picks.length), footprintPoses: picks.join(",") });
}

async function planOne(panel, exactJob) {
  const algorithm = $(".algorithm", panel).value;
  const variant = $(".variant", panel).value || null;
  const spinner = $(".spinner", panel);
  spinner.hidden = false;
  panel.setAttribute("aria-busy", "true");
  let ok = false;
  const gen = state.gen, panelGen = panel.gen;
  try {
    const out = await runJob(requestBody(algorithm, variant, readParams(panel), panel), panel);
    if (algorithm === "exact" && exactJob) exactJob.resolve(out);
    if (gen !== state.gen || panelGen !== panel.gen) return false; // its inputs changed meanwhile: not this answer's panel any more
    if (out.error) {
      showError(panel, out.error);
      $(".job-status", panel).textContent = out.code ? `failed (${out.code})` : "failed";
      if (out.code === "closed_environment") showCutBy(panel, out.details && out.details.layers);
      return false;
    }
    const job = out.job, res = job.result || {};
    panel.path = res.path || null;
    panel.poses = algorithm === "hybrid" ? res.poses || null : null;
    panel.headings = algorithm === "hybrid" ? null : res.poses || null; // the vehicle's own drawing shows hybrid's
    panel.robotRadius = job.request && job.request.robot_radius;
    panel.length = res.length;
    if (!state.frame && job.frame && job.frame.resolution) {
      state.frame = { resolution: job.frame.resolution, origin: job.frame.origin || [0, 0, 0] };
    }
    $(".length", panel).textContent = lengthText(res.length, res.length_m);
    $(".cost", panel).textContent = res.cost === null || res.cost === undefined ? "–" : lengthText(res.cost, res.cost_m);
    $(".min-clearance", panel).textContent = lengthText(res.min_clearance, res.min_clearance_m);
    Object.assign($("dl", panel).dataset, { cost: res.cost ?? "", minClearance: res.min_clearance ?? "", length: res.length ?? "" });
    $(".job-status", panel).textContent = job.status + (res.planner_status && res.planner_status !== "solved" ? ` (${res.planner_status})` : "");
    $(".iterations", panel).textContent = res.iterations ? String(res.iterations) : "–";
    $(".planning", panel).textContent = job.timings.planning_s === null ? "–" : `${fmt(job.timings.planning_s, 3)} s`;
    $(".total", panel).textContent = job.timings.total_s === null ? "–" : `${fmt(job.timings.total_s, 3)} s`;
    $(".job-id", panel).textContent = job.id;
    $(".seed", panel).textContent = String(job.seed);
    showPictureLink(panel, job.id, panelGen);
    if (job.error) showError(panel, `${job.error.message} (${job.error.code})`);
    if (job.error && job.error.code === "closed_environment" && job.request && job.request.layers) { // named in its message
      showCutBy(panel, job.request.layers.applied.filter((l) => job.error.message.includes(l.id)));
    }
    if (ITERATIVE.has(algorithm) && res.best_length_history && res.best_length_history.some((v) => v !== null)) {
      const img = $(".convergence", panel);
      // fetched (not img.src) so that the API key goes with it
      fetch(`/jobs/${job.id}/convergence.svg`, withKey({}))
        .then((r) => (r.ok ? r.blob() : Promise.reject(new Error(`HTTP ${r.status}`))))
        .then((b) => { img.src = URL.createObjectURL(b); img.hidden = false; })
        .catch(() => { img.hidden = true; });
    } else {
      const p = $(".no-plot", panel);
      p.textContent = ITERATIVE.has(algorithm) ? "No convergence plot: no feasible path was found."
        : `${LABELS[algorithm]} does not iterate: no convergence plot.`;
      p.hidden = false;
    }
    ok = job.status === "succeeded";
    return ok;
  } finally {
    spinner.hidden = true;
    panel.removeAttribute("aria-busy");
    draw(panel);
  }
}

/** The job's picture as a download link: fetched (not a plain href) so that the API key goes with it. */
function showPictureLink(panel, jobId, panelGen) {
  fetch(`/jobs/${jobId}/image.svg`, withKey({}))
    .then((r) => (r.ok ? r.blob() : Promise.reject(new Error(`HTTP ${r.status}`))))
    .then((b) => {
      if (panelGen !== panel.gen) return;
      const pic = $(".picture", panel);
      pic.href = URL.createObjectURL(b);
      pic.download = `job-${jobId}.svg`;
      pic.dataset.job = jobId;
      $(".job-links", panel).hidden = false;
    })
    .catch(() => { $(".job-links", panel).hidden = true; });
}

function presetOptimum(clearance) {
  const p = state.preset;
  const same = p && String(p.start) === String(state.start) && String(p.goal) === String(state.goal);
  return same && clearance === 0 && !(robotRadiusCells() > 0) && !usedLayerIds().length ? p.exact_length : undefined;
}

async function plan() {
  if (state.planning) return;
  if (!state.map || !state.start || !state.goal) { setStatus("pick a map, a start and a goal first", true); return; }
  const panels = $$(".panel");
  state.planning = true;
  $("#plan").disabled = true;
  $("#plan").setAttribute("aria-busy", "true");
  panels.forEach(clearPanel);
  drawAll();
  setStatus("planning…");
  const clearance = Number($("#clearance").value) || 0;
  // The exact optimum for any start and goal: the preset's when it applies, else plan `exact` alongside.
  state.optimum = presetOptimum(clearance);
  let exactJob = null;
  let exactDone;
  if (state.optimum === undefined) {
    exactJob = {};
    exactDone = new Promise((resolve) => { exactJob.resolve = resolve; });
    if (!panels.some((p) => $(".algorithm", p).value === "exact")) {
      runJob(requestBody("exact", null, {})).then(exactJob.resolve);
    }
    const gen = state.gen;
    exactDone.then((out) => {
      if (gen !== state.gen) return; // planned for inputs that changed since
      const res = out.job && out.job.result; // a disc's optimum (segments and arcs) is `optimum`, its polyline longer
      state.optimum = res ? res.optimum ?? res.length : null;
      $$(".panel").forEach(showOptimum);
    });
  }
  panels.forEach(showOptimum);
  try {
    const results = await Promise.all(panels.map((p) => planOne(p, exactJob).catch((e) => { showError(p, e.message); return false; })));
    if (exactDone) await exactDone;
    if (state.optimum !== undefined) $$(".panel").forEach(showOptimum);
    const failed = results.filter((r) => !r).length;
    setStatus(failed ? `done: ${failed} of ${results.length} planners found no path (see their panels)` : "done", failed > 0);
  } finally {
    state.planning = false;
    $("#plan").disabled = false;
    $("#plan").removeAttribute("aria-busy");
  }
}

// ---------------------------------------------------------------- fleet: stops, their matrix, a tour through them

const FLEET = { stop: "#4a148c", tour: "#8e24aa", unreached: "#b00020" };
const REASONS = {
  source_blocked: "its first stop is on a blocked cell or in the clearance margin",
  target_blocked: "its last stop is on a blocked cell or in the clearance margin",
  not_connected: "the two stops lie in different free areas",
  stopped: "the deadline passed first",
};
const METHODS = {
  fixed: "fixed: the stops in the order they were clicked",
  held_karp: "held_karp: the exact shortest order (up to 12 waypoints)",
  farthest_insertion: "farthest_insertion: a heuristic order (more than 12 waypoints)",
  vroom: "vroom: a heuristic order from the VROOM solver (more than 12 waypoints)",
};
const MAX_STOPS = 100;
// stops: cells in click order; gen: bumped by every change, so that an answer to older stops is dropped
const fleet = { stops: [], gen: 0, busy: false, tour: null };

function fleetMode() { return $("#fleet-mode").checked; }

/** A tour's point name (`start`, `waypoints[i]`) as the stop number on the map. */
function stopName(point) {
  if (point === "start") return "stop 1";
  const m = /^waypoints\[(\d+)\]$/.exec(point || "");
  return m ? `stop ${Number(m[1]) + 2}` : String(point);
}

/** A leg with no path: `{from_point, to_point, reason}` in a job, `{from, to, reason}` in a 422. */
function legText(leg) {
  const a = leg.from_point ?? leg.from, b = leg.to_point ?? leg.to;
  return `no path from ${stopName(a)} to ${stopName(b)}: ${REASONS[leg.reason] || leg.reason} (${leg.reason})`;
}

function fleetMessage(text, isError = false) {
  const el = $("#fleet-status");
  el.textContent = text;
  el.className = isError ? "error" : "";
}

function fleetError(text) {
  const err = $("#fleet-error");
  err.textContent = text;
  err.hidden = false;
}

function fleetButtons() {
  const few = fleet.stops.length < 2;
  for (const id of ["fleet-matrix", "fleet-tour"]) {
    $(`#${id}`).disabled = fleet.busy || few;
    $(`#${id}`).toggleAttribute("aria-busy", fleet.busy);
  }
  $("#fleet-spinner").hidden = !fleet.busy;
}

/** Take every matrix and tour off the screen (and drop any answer still on its way). */
function clearFleetResult() {
  fleet.gen += 1;
  fleet.tour = null;
  fleetMessage("");
  const err = $("#fleet-error");
  err.hidden = true;
  err.textContent = "";
  $("#tour-summary").hidden = true;
  $$("#tour-summary dd").forEach((dd) => { dd.textContent = "–"; dd.removeAttribute("title"); });
  $("#matrix-wrap").hidden = true;
  $("#matrix-table").replaceChildren();
}

function stopsChanged() {
  clearFleetResult();
  const n = fleet.stops.length;
  $("#fleet-stops").textContent = n
    ? `${n} stop${n === 1 ? "" : "s"}: ${fleet.stops.map((p, i) => `${i + 1} (${p[0]}, ${p[1]})`).join(" · ")}`
    : "no stops";
  fleetButtons();
  drawAll();
}

/** A click in fleet mode: on a stop removes it, on a free cell adds one. */
function toggleStop(panel, px, py, cell) {
  const hit = fleet.stops.findIndex((p) => near(panel, p, px, py));
  if (hit >= 0) {
    fleet.stops.splice(hit, 1);
    stopsChanged();
    fleetMessage(`stop removed; the stops after it are renumbered`);
    return;
  }
  if (blocked(cell)) { fleetMessage(`cell (${cell[0]}, ${cell[1]}) is blocked: a stop must be on a free cell`, true); return; }
  if (fleet.stops.length >= MAX_STOPS) { fleetMessage(`at most ${MAX_STOPS} stops here`, true); return; }
  fleet.stops.push(cell);
  stopsChanged();
  fleetMessage(`stop ${fleet.stops.length} at (${cell[0]}, ${cell[1]})`);
}

function drawFleet(g, panel) {
  const s = panel.scale, tour = fleet.tour, canvas = $("canvas", panel);
  if (tour) {
    const width = Math.min(5, Math.max(2.5, s / 5));
    for (const [colour, w] of [["#ffffff", width + 2], [FLEET.tour, width]]) {
      g.strokeStyle = colour;
      g.lineWidth = w;
      g.lineJoin = "round";
      for (const leg of tour.legs) {
        g.beginPath();
        leg.path.forEach((p, i) => { const [a, b] = toCanvas(panel, p); if (i) g.lineTo(a, b); else g.moveTo(a, b); });
        g.stroke();
      }
    }
  }
  const r = Math.min(11, Math.max(8, s * 0.5)); // legible numbers at any zoom
  g.textAlign = "center";
  g.textBaseline = "middle";
  fleet.stops.forEach((p, i) => {
    const [a, b] = toCanvas(panel, p);
    g.fillStyle = "#ffffff";
    g.strokeStyle = FLEET.stop;
    g.lineWidth = 2;
    g.fillRect(a - r, b - r, 2 * r, 2 * r);
    g.strokeRect(a - r, b - r, 2 * r, 2 * r);
    g.fillStyle = FLEET.stop;
    g.font = `bold ${Math.round(r * 1.3)}px sans-serif`;
    g.fillText(String(i + 1), a, b + 0.5);
    const visit = tour && tour.visits[i];
    if (visit) { // the visiting order: a round badge at the square's upper right
      const q = Math.max(7, r * 0.85), [bx, by] = [a + r, b - r];
      g.beginPath();
      g.arc(bx, by, q, 0, 2 * Math.PI);
      g.fillStyle = tour.reached[i] ? FLEET.tour : FLEET.unreached;
      g.fill();
      g.strokeStyle = "#ffffff";
      g.lineWidth = 1.5;
      g.stroke();
      g.fillStyle = "#ffffff";
      g.font = `bold ${Math.round(q * 1.35)}px sans-serif`;
      g.fillText(String(visit), bx, by + 0.5);
    }
  });
  g.textBaseline = "alphabetic";
  g.textAlign = "left";
  Object.assign(canvas.dataset, {
    stops: String(fleet.stops.length),
    tourLegs: tour ? String(tour.legs.length) : "0",
    visits: tour ? tour.visits.join(",") : "",
  });
}

function cellOf(tag, text, attrs = {}) {
  const el = document.createElement(tag);
  el.textContent = text;
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  return el;
}

function showMatrix(job, n) {
  const res = job.result;
  if (job.status !== "succeeded" || !res) {
    fleetError(job.error ? `${job.error.message} (${job.error.code})` : `matrix ${job.status}`);
    fleetMessage("no matrix", true);
    return;
  }
  const why = new Map(res.unreachable.map((u) => [`${u.source},${u.target}`, u.reason]));
  const unit = res.units === "m" ? "m" : "cells", digits = unit === "m" ? 3 : 4;
  const table = $("#matrix-table");
  table.append(cellOf("caption", `Distances in ${unit}, from the row's stop to the column's`));
  const head = document.createElement("tr");
  head.append(cellOf("th", "from \\ to", { scope: "col" }), ...res.distances[0].map((_, j) => cellOf("th", String(j + 1), { scope: "col" })));
  const thead = document.createElement("thead");
  thead.append(head);
  const tbody = document.createElement("tbody");
  res.distances.forEach((row, i) => {
    const tr = document.createElement("tr");
    tr.append(cellOf("th", String(i + 1), { scope: "row" }));
    row.forEach((d, j) => {
      if (d === null) {
        const reason = why.get(`${i},${j}`) || "not_connected";
        tr.append(cellOf("td", "—", { class: "none", title: `no path from stop ${i + 1} to stop ${j + 1}: ${REASONS[reason] || reason} (${reason})` }));
      } else {
        tr.append(cellOf("td", fmt(d, digits), { title: `stop ${i + 1} → stop ${j + 1}: ${d} ${unit}`, "data-value": String(d) }));
      }
    });
    tbody.append(tr);
  });
  table.append(thead, tbody);
  $("#matrix-wrap").hidden = false;
  const none = res.unreachable.filter((u) => u.source !== u.target).length;
  fleetMessage(`matrix: ${n} × ${n} stops, in ${unit}` + (none ? `; ${none} pairs have no path (—: point at one for why)` : ""), none > 0);
}

function showTour(job, n, roundtrip) {
  const res = job.result;
  if (job.status !== "succeeded" || !res) {
    const leg = res && res.failed_leg;
    fleetError(leg && job.error && job.error.code === "closed_environment" ? refusalText(leg)
      : job.error ? `${job.error.message} (${job.error.code})` : `tour ${job.status}`);
    fleetMessage("no tour", true);
    return;
  }
  // visiting order: stop 1 (the start) first, then waypoint order[k] (stop order[k] + 2) as number k + 2
  const visits = new Array(n).fill(null), reached = new Array(n).fill(false);
  visits[0] = 1;
  reached[0] = true;
  res.order.forEach((w, k) => { visits[w + 1] = k + 2; reached[w + 1] = k <= res.last_reached_index; });
  fleet.tour = { legs: res.legs, visits, reached };
  const back = roundtrip && res.complete ? " → 1" : "";
  const set = (cls, text, title) => { const dd = $(`#tour-summary .${cls}`); dd.textContent = text; if (title) dd.title = title; };
  const missed = res.order.slice(res.last_reached_index + 1).map((w) => w + 2);
  set("order", [1, ...res.order.map((w) => w + 2)].join(" → ") + back + (missed.length ? `; not reached: ${missed.join(", ")}` : ""));
  set("length", `${fmt(res.length)} cells${Number.isFinite(res.length_m) ? ` (${res.length_m.toFixed(3)} m)` : metres(res.length)}`);
  const how = METHODS[res.method.split("+")[0]] || res.method;
  set("method", res.method, how + (res.method.includes("+") ? ", then improved by local search" : ""));
  set("optimal", res.proven_optimal ? "yes" : "no");
  const last = res.last_reached_index >= 0 ? `stop ${res.order[res.last_reached_index] + 2}` : "stop 1 (the start)";
  set("complete", res.complete ? `complete: ${res.legs.length} legs` : `partial: ${legText(res.failed_leg)}; the tour ends at ${last}`);
  $("#tour-summary .complete").className = res.complete ? "complete" : "complete partial";
  $("#tour-summary").hidden = false;
  fleetMessage(res.complete ? "tour: done" : "tour: partial, not every stop is reached (red badges)", !res.complete);
  drawAll();
}

function refusalText(leg) {
  return `No tour: ${legText(leg)}. Tick “allow partial” to see the tour up to that leg. (closed_environment)`;
}

async function runFleet(kind) {
  if (fleet.busy) return;
  if (!state.map || fleet.stops.length < 2) { fleetMessage("add at least two stops first: tick “Clicks add stops”, then click the map", true); return; }
  clearFleetResult();
  const gen = fleet.gen, stops = fleet.stops.map((p) => [...p]);
  // stops are cells: the robot's radius (a disc) or the clearance in cells; the ticked keepout and obstacle layers
  const radius = robotRadiusCells();
  const base = { map: mapRef(BLOCKING), ...(radius > 0 ? { robot_radius: radius } : { clearance: lengthCells(Number($("#clearance").value) || 0) }) };
  const roundtrip = $("#tour-roundtrip").checked;
  const body = kind === "matrix" ? { ...base, points: stops } : {
    ...base, start: stops[0], waypoints: stops.slice(1), order: $("#tour-optimize").checked ? "optimize" : "fixed",
    roundtrip, allow_partial: $("#tour-partial").checked,
  };
  fleet.busy = true;
  fleetButtons();
  const slow = usedLayerIds(["speed"]).length;
  fleetMessage(`computing the ${kind}…` + (slow ? " (speed zones apply to plans only)" : ""));
  try {
    let job = null, error = null;
    try { job = await postJob(`/${kind}`, body); } catch (e) { error = e; }
    if (gen !== fleet.gen) return; // the stops, the map or the clearance changed meanwhile: a stale answer
    if (error) {
      const leg = error.body && error.body.failed_leg;
      fleetError(leg ? refusalText(leg) : error.status === 401 ? `${error.message}: enter an API key at the top` : error.message);
      fleetMessage(`no ${kind}`, true);
    } else if (kind === "matrix") {
      showMatrix(job, stops.length);
    } else {
      showTour(job, stops.length, roundtrip);
    }
  } finally {
    fleet.busy = false;
    fleetButtons();
  }
}

function installFleet() {
  $("#fleet-mode").addEventListener("change", () => {
    $("#hint").textContent = fleetMode()
      ? "Fleet: click the map to add a numbered stop, click a stop to remove it; untick “Clicks add stops” to set start and goal again."
      : "Click the map to set the start, then the goal; drag a marker to move it; or type x and y above.";
  });
  $("#fleet-clear").addEventListener("click", () => { fleet.stops = []; stopsChanged(); });
  $("#fleet-matrix").addEventListener("click", () => runFleet("matrix"));
  $("#fleet-tour").addEventListener("click", () => runFleet("tour"));
  // a tour's options change what it is: the one on screen no longer answers them
  for (const id of ["tour-optimize", "tour-roundtrip", "tour-partial"]) {
    $(`#${id}`).addEventListener("change", () => { if (fleet.tour || !$("#fleet-error").hidden) { clearFleetResult(); drawAll(); } });
  }
  stopsChanged();
}

// ---------------------------------------------------------------- many robots: MAPF, played back step by step

// one colour per agent, as the job's picture draws them (service/pictures/render.py agent_colour)
const AGENT_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f00", "#3949ab"];
const agentColour = (i) => (i < AGENT_COLOURS.length ? AGENT_COLOURS[i] : `hsl(${(i * 137.508) % 360}, 70%, 40%)`);
const MAX_AGENTS = 500;
const STEPS_PER_S = 4;
// agents: {start, goal} cells (goal null while its start waits for one); gen: bumped by every change (stale answers dropped)
const mapf = { agents: [], gen: 0, busy: false, job: null, t: 0, playing: false, raf: 0, components: null };

function mapfMode() { return $("#mapf-mode").checked; }

function mapfMessage(text, isError = false) {
  const el = $("#mapf-status");
  el.textContent = text;
  el.className = isError ? "error" : "";
}

/** Agent i's cell at step t: once its path ends it waits at its goal. */
function cellAt(path, t) { return path[Math.min(t, path.length - 1)]; }

/** Where every agent is at step t (integer t: a cell; fractional, between two cells); null without a solution. */
function mapfPositions(t) {
  const res = mapf.job && mapf.job.result;
  if (!res) return null;
  const k = Math.floor(t), f = t - k;
  return res.paths.map((p) => {
    const [a, b] = [cellAt(p, k), cellAt(p, k + 1)];
    return f ? [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])] : [...a];
  });
}

function mapfButtons() {
  const complete = mapf.agents.length > 0 && mapf.agents.every((a) => a.goal);
  $("#mapf-solve").disabled = mapf.busy || !complete;
  $("#mapf-solve").toggleAttribute("aria-busy", mapf.busy);
  $("#mapf-random").disabled = mapf.busy;
  $("#mapf-spinner").hidden = !mapf.busy;
}

function stopPlaying() {
  mapf.playing = false;
  cancelAnimationFrame(mapf.raf);
  $("#mapf-play").textContent = "Play";
  $("#mapf-play").setAttribute("aria-label", "play");
}

/** Take the solution off the screen (and drop any answer still on its way). */
function clearMapfResult() {
  mapf.gen += 1;
  stopPlaying();
  mapf.job = null;
  mapf.t = 0;
  mapfMessage("");
  const err = $("#mapf-error");
  err.hidden = true;
  err.textContent = "";
  $("#mapf-summary").hidden = true;
  $$("#mapf-summary dd").forEach((dd) => { dd.textContent = "–"; });
  $("#mapf-player").hidden = true;
  const link = $("#mapf-picture");
  if (link.href) URL.revokeObjectURL(link.href);
  link.removeAttribute("href");
  link.hidden = true;
}

function agentsChanged() {
  clearMapfResult();
  const n = mapf.agents.length;
  $("#mapf-agents").textContent = n
    ? `${n} agent${n === 1 ? "" : "s"}: ` + mapf.agents.map((a, i) => `${i + 1} (${a.start.join(", ")})→${a.goal ? `(${a.goal.join(", ")})` : "?"}`).join(" · ")
    : "no agents";
  mapfButtons();
  drawAll();
}

/** A click with “Clicks add agents”: on an agent's start or goal removes it; else a start, then its goal. */
function toggleAgent(panel, px, py, cell) {
  const hit = mapf.agents.findIndex((a) => near(panel, a.start, px, py) || near(panel, a.goal, px, py));
  if (hit >= 0) {
    mapf.agents.splice(hit, 1);
    agentsChanged();
    mapfMessage("agent removed; the agents after it are renumbered");
    return;
  }
  const same = (p) => p && p[0] === cell[0] && p[1] === cell[1];
  if (blocked(cell)) { mapfMessage(`cell (${cell[0]}, ${cell[1]}) is blocked: agents stand on free cells`, true); return; }
  const last = mapf.agents[mapf.agents.length - 1];
  if (last && !last.goal) {
    if (mapf.agents.some((a) => same(a.goal))) { mapfMessage(`another agent's goal is (${cell[0]}, ${cell[1]}): goals must differ`, true); return; }
    last.goal = cell;
    agentsChanged();
    mapfMessage(`agent ${mapf.agents.length}: goal (${cell[0]}, ${cell[1]})`);
    return;
  }
  if (mapf.agents.some((a) => same(a.start))) { mapfMessage(`another agent starts at (${cell[0]}, ${cell[1]}): starts must differ`, true); return; }
  if (mapf.agents.length >= MAX_AGENTS) { mapfMessage(`at most ${MAX_AGENTS} agents here`, true); return; }
  mapf.agents.push({ start: cell, goal: null });
  agentsChanged();
  mapfMessage(`agent ${mapf.agents.length}: start (${cell[0]}, ${cell[1]}); now click its goal`);
}

/** The free cells' 4-connected areas (an area id per cell, -1 blocked), computed once per map. */
function components() {
  if (mapf.components && mapf.components.map === state.map) return mapf.components.ids;
  const m = state.map, ids = new Int32Array(m.width * m.height).fill(-1);
  let next = 0;
  for (let c = 0; c < ids.length; c++) {
    if (ids[c] !== -1 || m.grid[Math.floor(c / m.width)][c % m.width]) continue;
    const stack = [c];
    ids[c] = next;
    while (stack.length) {
      const k = stack.pop(), x = k % m.width, y = Math.floor(k / m.width);
      for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]]) {
        const u = x + dx, v = y + dy, j = v * m.width + u;
        if (u >= 0 && v >= 0 && u < m.width && v < m.height && ids[j] === -1 && !m.grid[v][u]) { ids[j] = next; stack.push(j); }
      }
    }
    next += 1;
  }
  mapf.components = { map: state.map, ids };
  return ids;
}

/** n agents on random free cells, every start and every goal distinct, each goal in its start's area. */
function randomAgents(n) {
  const m = state.map, ids = components();
  const free = [];
  ids.forEach((id, c) => { if (id >= 0) free.push(c); });
  for (let i = free.length - 1; i > 0; i--) { const j = Math.floor(Math.random() * (i + 1)); [free[i], free[j]] = [free[j], free[i]]; }
  const byArea = new Map();
  for (const c of free) { const a = ids[c]; if (!byArea.has(a)) byArea.set(a, []); byArea.get(a).push(c); }
  const used = new Set(), out = [];
  for (const s of free) {
    if (out.length >= n) break;
    const pool = byArea.get(ids[s]);
    while (pool.length && (used.has(pool[pool.length - 1]) || pool[pool.length - 1] === s)) pool.pop();
    const g = pool.pop();
    if (g === undefined) continue;
    used.add(g); // goals distinct; starts are distinct by the shuffle
    out.push({ start: [s % m.width, Math.floor(s / m.width)], goal: [g % m.width, Math.floor(g / m.width)] });
  }
  return out;
}

function drawMapf(g, panel) {
  const s = panel.scale, canvas = $("canvas", panel), res = mapf.job && mapf.job.result;
  const r = Math.min(9, Math.max(3, s * 0.4));
  const diamond = ([a, b], d) => { g.beginPath(); g.moveTo(a, b - d); g.lineTo(a + d, b); g.lineTo(a, b + d); g.lineTo(a - d, b); g.closePath(); };
  const drawn = res ? mapfPositions(mapf.t) : null;
  mapf.agents.forEach((a, i) => {
    const colour = agentColour(i);
    if (a.goal) { // goal: a white diamond in the agent's colour
      diamond(toCanvas(panel, a.goal), r * 1.2);
      g.fillStyle = "#ffffff";
      g.strokeStyle = colour;
      g.lineWidth = 2;
      g.fill();
      g.stroke();
    }
    if (res && res.paths[i]) { // its trail so far, faint ahead
      const path = res.paths[i], k = Math.min(Math.floor(mapf.t), path.length - 1);
      g.lineJoin = "round";
      g.lineWidth = Math.max(1.5, Math.min(4, s / 5));
      for (const [part, alpha] of [[path, 0.25], [[...path.slice(0, k + 1), drawn[i]], 0.9]]) {
        g.globalAlpha = alpha;
        g.strokeStyle = colour;
        g.beginPath();
        part.forEach((p, j) => { const [x, y] = toCanvas(panel, p); if (j) g.lineTo(x, y); else g.moveTo(x, y); });
        g.stroke();
      }
      g.globalAlpha = 1;
    }
    const [x, y] = toCanvas(panel, drawn ? drawn[i] : a.start); // the agent: a disc where it is
    g.beginPath();
    g.arc(x, y, r, 0, 2 * Math.PI);
    g.fillStyle = colour;
    g.strokeStyle = drawn ? "#000000" : "#ffffff";
    g.lineWidth = 1.5;
    g.fill();
    g.stroke();
    if (r >= 6) {
      g.fillStyle = "#ffffff";
      g.font = `bold ${Math.round(r * 1.1)}px sans-serif`;
      g.textAlign = "center";
      g.textBaseline = "middle";
      g.fillText(String(i + 1), x, y + 0.5);
      g.textAlign = "left";
      g.textBaseline = "alphabetic";
    }
  });
  Object.assign(canvas.dataset, {
    mapfAgents: String(mapf.agents.length),
    mapfT: res ? String(mapf.t) : "",
    mapfPositions: drawn ? JSON.stringify(drawn) : "",
  });
}

/** Show step t (slider, its label, the map). */
function showStep(t) {
  const res = mapf.job && mapf.job.result;
  if (!res) return;
  mapf.t = Math.max(0, Math.min(t, res.makespan));
  const k = Math.floor(mapf.t);
  $("#mapf-t").value = String(k);
  const out = $("#mapf-t-value");
  out.textContent = `t = ${k} / ${res.makespan}`;
  out.dataset.t = String(k);
  const arrived = res.paths.filter((p) => k >= p.length - 1).length;
  $("#mapf-t").setAttribute("aria-valuetext", `step ${k} of ${res.makespan}, ${arrived} of ${res.paths.length} agents at their goals`);
  drawAll();
}

function togglePlay() {
  const res = mapf.job && mapf.job.result;
  if (!res) return;
  if (mapf.playing) { stopPlaying(); showStep(Math.floor(mapf.t)); return; }
  if (mapf.t >= res.makespan) mapf.t = 0;
  mapf.playing = true;
  $("#mapf-play").textContent = "Pause";
  $("#mapf-play").setAttribute("aria-label", "pause");
  let before = performance.now();
  const gen = mapf.gen;
  const tick = (now) => {
    if (!mapf.playing || gen !== mapf.gen) return;
    const t = mapf.t + ((now - before) / 1000) * STEPS_PER_S;
    before = now;
    if (t >= res.makespan) { stopPlaying(); showStep(res.makespan); return; }
    showStep(t);
    mapf.raf = requestAnimationFrame(tick);
  };
  mapf.raf = requestAnimationFrame(tick);
}

function showMapf(job) {
  const res = job.result;
  if (job.status !== "succeeded" || !res) {
    const err = $("#mapf-error");
    err.textContent = job.error ? `${job.error.message} (${job.error.code})` : `mapf job ${job.status}`;
    err.hidden = false;
    mapfMessage("no solution", true);
    return;
  }
  mapf.job = job;
  const set = (cls, text) => { $(`#mapf-summary .${cls}`).textContent = text; };
  set("agents", String(res.paths.length));
  set("soc", String(res.sum_of_costs));
  set("makespan", String(res.makespan));
  set("bounds", `sum of costs ≥ ${res.sum_of_costs_lower_bound}, makespan ≥ ${res.makespan_lower_bound}`);
  set("optimal", res.proven_optimal ? "yes (sum of costs)" : "no");
  set("solver", job.solver);
  Object.assign($("#mapf-summary").dataset, {
    sumOfCosts: String(res.sum_of_costs), makespan: String(res.makespan), jobId: job.id,
    sumOfCostsLowerBound: String(res.sum_of_costs_lower_bound), makespanLowerBound: String(res.makespan_lower_bound),
  });
  $("#mapf-summary").hidden = false;
  $("#mapf-t").max = String(res.makespan);
  $("#mapf-player").hidden = false;
  const gen = mapf.gen, link = $("#mapf-picture");
  fetch(`/jobs/${job.id}/image.svg`, withKey({})) // fetched (not a plain link) so that the API key goes with it
    .then((r) => (r.ok ? r.blob() : Promise.reject(new Error(`HTTP ${r.status}`))))
    .then((b) => { if (gen !== mapf.gen) return; link.href = URL.createObjectURL(b); link.download = `mapf-${job.id}.svg`; link.hidden = false; })
    .catch(() => { link.hidden = true; });
  mapfMessage(`solved: ${res.paths.length} agents, sum of costs ${res.sum_of_costs}, makespan ${res.makespan}; press Play or move the slider`);
  showStep(0);
}

async function solveMapf() {
  if (mapf.busy) return;
  if (!state.map || !mapf.agents.length || !mapf.agents.every((a) => a.goal)) {
    mapfMessage("add agents first: tick “Clicks add agents” and click a start, then its goal (or Random agents)", true);
    return;
  }
  clearMapfResult();
  const gen = mapf.gen;
  // the ticked keepout and obstacle layers (POST /mapf refuses speed zones: it ranks no costs)
  const body = { map: mapRef(BLOCKING), agents: mapf.agents.map((a) => ({ start: a.start, goal: a.goal })), solver: $("#mapf-solver").value };
  mapf.busy = true;
  mapfButtons();
  mapfMessage(`solving ${body.agents.length} agents with ${body.solver}…`);
  try {
    let job = null, error = null;
    try { job = await postJob("/mapf", body); } catch (e) { error = e; }
    if (gen !== mapf.gen) return; // the agents, the map or the solver changed meanwhile: a stale answer
    if (error) {
      const err = $("#mapf-error");
      err.textContent = error.status === 401 ? `${error.message}: enter an API key at the top` : error.message;
      err.hidden = false;
      mapfMessage("refused", true);
    } else {
      showMapf(job);
    }
  } finally {
    mapf.busy = false;
    mapfButtons();
  }
}

function installMapf() {
  const hint = $("#hint"), normal = hint.textContent;
  $("#mapf-mode").addEventListener("change", () => {
    if (mapfMode() && fleetMode()) { $("#fleet-mode").checked = false; }
    hint.textContent = mapfMode()
      ? "Many robots: click a start, then its goal, for each agent; click an agent's start or goal to remove it; untick “Clicks add agents” to set start and goal again."
      : normal;
  });
  $("#fleet-mode").addEventListener("change", () => { if (fleetMode()) $("#mapf-mode").checked = false; });
  $("#mapf-clear").addEventListener("click", () => { mapf.agents = []; agentsChanged(); });
  $("#mapf-random").addEventListener("click", () => {
    if (!state.map) return;
    const n = Math.max(1, Math.min(MAX_AGENTS, parseInt($("#mapf-n").value, 10) || 1));
    mapf.agents = randomAgents(n);
    agentsChanged();
    mapfMessage(mapf.agents.length < n ? `only ${mapf.agents.length} agents fit on this map's free cells` : `${n} random agents`, mapf.agents.length < n);
  });
  $("#mapf-solver").addEventListener("change", () => { if (mapf.job || !$("#mapf-error").hidden) { clearMapfResult(); drawAll(); } });
  $("#mapf-solve").addEventListener("click", solveMapf);
  $("#mapf-play").addEventListener("click", togglePlay);
  $("#mapf-t").addEventListener("input", (e) => { stopPlaying(); showStep(Number(e.target.value)); });
  agentsChanged();
  // for tests and the console: where the agents are at step t, and the job on screen
  window.gridplanMapf = {
    positions: (t) => mapfPositions(Math.max(0, Math.floor(t))),
    job: () => mapf.job,
    agents: () => mapf.agents.map((a) => ({ start: [...a.start], goal: a.goal && [...a.goal] })),
    t: () => mapf.t,
    playing: () => mapf.playing,
  };
}

// ---------------------------------------------------------------- maps

/** Show map `mapId` (a preset's, an upload's, a version's). `keep`: a start and goal to keep
 * where they are still free cells of it (a new version of the same map). */
async function loadMap(mapId, preset, frame, keep = null) {
  const before = state.map;
  const m = await api(`/maps/${mapId}`);
  m.flat = Uint8Array.from(m.grid.flat(), (v) => (v ? 1 : 0)); // row-major, one byte a cell
  state.map = m;
  state.image = mapImage();
  state.preset = preset;
  if (!preset) $("#preset").value = "";
  const res = m.resolution ?? (frame && frame.resolution);
  const origin = m.origin ?? (frame && frame.origin);
  const hadFrame = Boolean(state.frame);
  state.frame = res ? { resolution: res, origin: origin || [0, 0, 0] } : null;
  if (!keep || hadFrame !== Boolean(state.frame)) $("#y-up").checked = Boolean(state.frame);
  if (!before || before.width !== m.width || before.height !== m.height) fitView(); // a version keeps the view
  unitsForMap();
  const free = (p) => p && p[0] >= 0 && p[1] >= 0 && p[0] <= m.width - 1 && p[1] <= m.height - 1 && !blocked([Math.round(p[0]), Math.round(p[1])]);
  state.start = preset ? preset.start : keep && free(keep.start) ? keep.start : null;
  state.goal = preset ? preset.goal : keep && free(keep.goal) ? keep.goal : null;
  state.next = state.start && !state.goal ? "goal" : "start";
  edits.changes = [];
  edits.drag = null;
  editsChanged();
  showVersion();
  for (const id of ["start-x", "goal-x"]) $(`#${id}`).max = m.width - 1;
  for (const id of ["start-y", "goal-y"]) $(`#${id}`).max = m.height - 1;
  $$(".panel").forEach(clearPanel);
  fleet.stops = [];
  stopsChanged();
  mapf.agents = [];
  agentsChanged();
  pointsChanged();
  const info = $("#map-info");
  info.className = "";
  info.textContent = `${m.width} × ${m.height} cells` + (state.frame ? `, ${state.frame.resolution} m per cell` : ", no frame (cells only)")
    + (preset ? ` (${preset.name})` : "");
  setStatus(preset ? `preset ${preset.name}: start and goal set` : "map loaded: click the start, then the goal");
  zones.shapes = [];
  zones.poly = null;
  zones.layers = [];
  zones.cells = new Map();
  showLayers();
  zonesChanged();
  viewChanged();
  await Promise.all([loadLayers(), loadVersions()]);
}

async function upload(event) {
  event.preventDefault();
  const file = $("#upload").files[0], yamlFile = $("#upload-yaml").files[0];
  const info = $("#map-info");
  if (!file) { info.textContent = "choose an image (or a .map file) first"; info.className = "error"; return; }
  let out;
  try {
    if (file.name.toLowerCase().endsWith(".map")) {
      out = await api("/maps", {
        method: "POST", headers: { "Content-Type": "application/json" },
        body: JSON.stringify({ format: "movingai", text: await file.text() }),
      });
    } else {
      const form = new FormData();
      form.append("image", file);
      if (yamlFile) form.append("yaml", yamlFile);
      out = await api("/maps/upload", { method: "POST", body: form });
    }
  } catch (err) {
    info.textContent = `upload failed: ${err.message}`;
    info.className = "error";
    return;
  }
  $("#preset").value = "";
  await loadMap(out.id, null, out);
}

async function init() {
  installKeyField();
  const [presets, algorithms] = await Promise.all([api("/presets"), api("/algorithms")]);
  state.algorithms = algorithms;
  const sel = $("#preset");
  sel.innerHTML = `<option value="">(choose)</option>` +
    presets.map((p) => `<option value="${p.name}" title="${p.description.replace(/"/g, "&quot;")}">${p.name}</option>`).join("");
  sel.addEventListener("change", () => {
    const p = presets.find((q) => q.name === sel.value);
    if (p) loadMap(p.map_id, p).catch((e) => setStatus(e.message, true));
  });
  $("#upload-form").addEventListener("submit", (e) => upload(e).catch((err) => setStatus(err.message, true)));
  for (const which of ["start", "goal"]) {
    for (const axis of ["x", "y"]) $(`#${which}-${axis}`).addEventListener("change", () => onTyped(which));
  }
  installMapTool();
  installZones();
  for (const id of ["clearance", "robot-radius"]) $(`#${id}`).addEventListener("change", () => { resultsStale(); clearFleetResult(); drawAll(); });
  for (const id of ["goal-tolerance", "start-tolerance", "timeout", "goal-yaw", "costs", "cost-inflation", "cost-scaling", "cost-weight"]) {
    $(`#${id}`).addEventListener("change", () => { resultsStale(); drawAll(); });
  }
  installFleet();
  installMapf();
  $("#y-up").addEventListener("change", () => { // the same part of the map stays in view, turned over
    if (state.map && view.cy !== null) view.cy = state.map.height - view.cy;
    viewChanged();
  });
  $("#panels").append(makePanel("mpso"), makePanel("thetastar"));
  $("#add-panel").addEventListener("click", () => {
    const panel = makePanel("mga");
    $("#panels").append(panel);
    draw(panel);
    $(".algorithm", panel).focus();
  });
  $("#plan").addEventListener("click", plan);
  window.addEventListener("resize", drawAll);
  const linked = /^#map=([0-9a-f]{64})$/.exec(location.hash); // a link to one map (a version's "back" link)
  if (linked) await loadMap(linked[1], null, null).catch((e) => setStatus(e.message, true));
  document.body.dataset.ready = "1";
}

init().catch((e) => setStatus(e.status === 401 ? `${e.message}: enter an API key at the top` : e.message, true));
