// gridplan viewer: no framework, no CDN; talks to the service's own JSON API.
"use strict";

const LABELS = { mga: "MGA*", mpso: "MPSO*", astar: "A*", thetastar: "Theta*", exact: "Exact" };
const ABOUT = {
  mga: "Modified genetic algorithm (the paper's §3): a population of paths improved by crossover and regeneration.",
  mpso: "Modified particle swarm (the paper's §4): a swarm steps toward the goal; the best particle grows the path.",
  astar: "A* on the 8-connected grid: the shortest path through cell centres and diagonals (not any-angle).",
  thetastar: "Theta*: any-angle A* with line-of-sight shortcuts; near-optimal and fast.",
  exact: "The exact any-angle optimum (visibility graph): the reference for every ratio.",
};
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

/** Grid point to canvas pixel (the centre of a cell for integers). */
function toCanvas(panel, [x, y]) {
  const s = panel.scale, h = state.map.height;
  const yy = yUp() ? h - 1 - y : y;
  return [M.left + (x + 0.5) * s, M.top + (yy + 0.5) * s];
}

/** Canvas pixel to the cell under it, or null outside the map. */
function toCell(panel, px, py) {
  const s = panel.scale, m = state.map;
  const x = Math.floor((px - M.left) / s);
  let y = Math.floor((py - M.top) / s);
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
  const s = cellSize(panel);
  panel.scale = s;
  const mw = m.width * s, mh = m.height * s;
  canvas.width = Math.ceil(M.left + mw + M.right);
  canvas.height = Math.ceil(M.top + mh + M.bottom);
  Object.assign(canvas.dataset, { left: M.left, top: M.top, scale: s, yUp: yUp() ? "1" : "0" });
  const g = canvas.getContext("2d");
  g.fillStyle = "#ffffff";
  g.fillRect(0, 0, canvas.width, canvas.height);
  const clearance = Number($("#clearance").value) || 0;
  if (clearance > 0 && s >= 2) { // the clearance margin around blocked cells, where it is visible
    g.save();
    g.beginPath();
    g.rect(M.left, M.top, mw, mh);
    g.clip();
    g.fillStyle = COLOURS.margin;
    const half = (0.5 + clearance) * s;
    m.grid.forEach((row, y) => row.forEach((v, x) => {
      if (!v) return;
      const [a, b] = toCanvas(panel, [x, y]);
      g.fillRect(a - half, b - half, 2 * half, 2 * half);
    }));
    g.restore();
  }
  g.imageSmoothingEnabled = false;
  g.save();
  if (yUp()) { g.translate(0, 2 * M.top + mh); g.scale(1, -1); }
  g.drawImage(state.image, M.left, M.top, mw, mh);
  g.restore();
  g.strokeStyle = "#888";
  g.lineWidth = 1;
  g.strokeRect(M.left - 0.5, M.top - 0.5, mw + 1, mh + 1);
  drawAxes(g, panel, mw, mh);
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
  const r = Math.min(11, Math.max(6, s * 0.45));
  if (state.start) drawMarker(g, "start", toCanvas(panel, state.start), r);
  if (state.goal) drawMarker(g, "goal", toCanvas(panel, state.goal), r);
  canvas.dataset.pathPoints = path ? String(path.length) : "0";
}

function drawAxes(g, panel, mw, mh) {
  const m = state.map, s = panel.scale;
  g.fillStyle = "#222";
  g.strokeStyle = "#222";
  g.font = "11px sans-serif";
  const bottom = M.top + mh;
  const sx = Math.max(niceStep(m.width, 6), niceStep(36 / s, 1));
  g.textAlign = "center";
  for (let k = 0; k < m.width; k += sx) {
    const [a] = toCanvas(panel, [k, 0]);
    g.beginPath(); g.moveTo(a, bottom); g.lineTo(a, bottom + 4); g.stroke();
    g.fillText(String(k), a, bottom + 14);
  }
  const sy = Math.max(niceStep(m.height, 6), niceStep(24 / s, 1));
  g.textAlign = "right";
  for (let k = 0; k < m.height; k += sy) {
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

function showPoints() {
  for (const [key, pt] of [["start", state.start], ["goal", state.goal]]) {
    $(`#${key}-x`).value = pt ? pt[0] : "";
    $(`#${key}-y`).value = pt ? pt[1] : "";
  }
}

function pointsChanged() {
  state.optimum = null;
  $$(".panel").forEach((p) => { p.path = null; });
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
  setPoint(which, [Number(x), Number(y)]); // a refused value stays in the field, to be fixed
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

function attachCanvas(panel) {
  const canvas = $("canvas", panel);
  let drag = null, moved = false;
  canvas.addEventListener("pointerdown", (e) => {
    if (!state.map) return;
    const [px, py] = eventPoint(panel, e);
    drag = near(panel, state.goal, px, py) ? "goal" : near(panel, state.start, px, py) ? "start" : null;
    moved = false;
    if (drag) canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!state.map) return;
    const [px, py] = eventPoint(panel, e);
    const cell = toCell(panel, px, py);
    showCursor(cell);
    if (drag && cell && !blocked(cell)) {
      moved = true;
      state[drag] = cell;
      showPoints();
      drawAll();
    }
  });
  canvas.addEventListener("pointerleave", () => showCursor(null));
  canvas.addEventListener("pointerup", (e) => {
    if (!state.map) return;
    const [px, py] = eventPoint(panel, e);
    const cell = toCell(panel, px, py);
    if (drag) {
      const which = drag;
      drag = null;
      if (moved) { if (cell) setPoint(which, cell); else pointsChanged(); return; }
    }
    if (!cell) return;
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
      <button type="button" class="remove" title="Remove this panel" aria-label="remove planner ${index + 1}">✕</button>
    </div>
    <details class="params"><summary>Parameters</summary><div class="param-list"></div></details>
    <canvas width="10" height="10" aria-label="map with start, goal and path"></canvas>
    <div class="error" role="alert" hidden></div>
    <dl>
      <dt>length</dt><dd class="length">–</dd>
      <dt>exact optimum</dt><dd class="optimum">–</dd>
      <dt>ratio to optimum</dt><dd class="ratio">–</dd>
      <dt>status</dt><dd class="job-status">–</dd>
      <dt>iterations</dt><dd class="iterations">–</dd>
      <dt>planning time</dt><dd class="planning">–</dd>
      <dt>total time</dt><dd class="total">–</dd>
    </dl>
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
    $(".variant", panel).title = VARIANT_ABOUT[$(".variant", panel).value] || "";
  };
  algoSel.addEventListener("change", () => { refill(); clearPanel(panel); draw(panel); });
  $(".variant", panel).addEventListener("change", (e) => { e.target.title = VARIANT_ABOUT[e.target.value] || ""; });
  $(".remove", panel).addEventListener("click", () => { if ($$(".panel").length > 1) panel.remove(); });
  refill();
  attachCanvas(panel);
  return panel;
}

function clearPanel(panel) {
  panel.path = null;
  for (const k of ["length", "optimum", "ratio", "job-status", "iterations", "planning", "total"]) $(`.${k}`, panel).textContent = "–";
  const err = $(".error", panel);
  err.hidden = true;
  err.textContent = "";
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
  $(".optimum", panel).textContent = opt === undefined ? "computing…" : opt === null ? "–" : `${fmt(opt)} cells${metres(opt)}`;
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

async function runJob(body) {
  try {
    const job = await api("/plan?wait=60", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    return { job: await waitForJob(job) };
  } catch (err) {
    const jobId = err.body && err.body.job_id;
    return { error: err.message, jobId, code: err.body && err.body.code };
  }
}

function requestBody(algorithm, variant, params) {
  return {
    map: { id: state.map.id }, start: state.start, goal: state.goal,
    algorithm, variant, params, clearance: Number($("#clearance").value) || 0,
  };
}

async function planOne(panel, exactJob) {
  const algorithm = $(".algorithm", panel).value;
  const variant = $(".variant", panel).value || null;
  const spinner = $(".spinner", panel);
  spinner.hidden = false;
  panel.setAttribute("aria-busy", "true");
  let ok = false;
  try {
    const out = await runJob(requestBody(algorithm, variant, readParams(panel)));
    if (algorithm === "exact" && exactJob) exactJob.resolve(out);
    if (out.error) {
      showError(panel, out.error);
      $(".job-status", panel).textContent = out.code ? `failed (${out.code})` : "failed";
      return false;
    }
    const job = out.job, res = job.result || {};
    panel.path = res.path || null;
    panel.length = res.length;
    if (!state.frame && job.frame && job.frame.resolution) {
      state.frame = { resolution: job.frame.resolution, origin: job.frame.origin || [0, 0, 0] };
    }
    const inMetres = Number.isFinite(res.length_m) ? ` (${res.length_m.toFixed(3)} m)` : metres(res.length);
    $(".length", panel).textContent = res.length === null || res.length === undefined ? "–" : `${fmt(res.length)} cells${inMetres}`;
    $(".job-status", panel).textContent = job.status + (res.planner_status && res.planner_status !== "solved" ? ` (${res.planner_status})` : "");
    $(".iterations", panel).textContent = res.iterations ? String(res.iterations) : "–";
    $(".planning", panel).textContent = job.timings.planning_s === null ? "–" : `${fmt(job.timings.planning_s, 3)} s`;
    $(".total", panel).textContent = job.timings.total_s === null ? "–" : `${fmt(job.timings.total_s, 3)} s`;
    if (job.error) showError(panel, `${job.error.message} (${job.error.code})`);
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

function presetOptimum(clearance) {
  const p = state.preset;
  const same = p && String(p.start) === String(state.start) && String(p.goal) === String(state.goal);
  return same && clearance === 0 ? p.exact_length : undefined;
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
    exactDone.then((out) => {
      state.optimum = out.job && out.job.result ? out.job.result.length : null;
      $$(".panel").forEach(showOptimum);
    });
  }
  panels.forEach(showOptimum);
  try {
    const results = await Promise.all(panels.map((p) => planOne(p, exactJob).catch((e) => { showError(p, e.message); return false; })));
    if (exactDone) await exactDone;
    $$(".panel").forEach(showOptimum);
    const failed = results.filter((r) => !r).length;
    setStatus(failed ? `done: ${failed} of ${results.length} planners found no path (see their panels)` : "done", failed > 0);
  } finally {
    state.planning = false;
    $("#plan").disabled = false;
    $("#plan").removeAttribute("aria-busy");
  }
}

// ---------------------------------------------------------------- maps

async function loadMap(mapId, preset, frame) {
  state.map = await api(`/maps/${mapId}`);
  state.image = mapImage();
  state.preset = preset;
  const m = state.map;
  const res = m.resolution ?? (frame && frame.resolution);
  const origin = m.origin ?? (frame && frame.origin);
  state.frame = res ? { resolution: res, origin: origin || [0, 0, 0] } : null;
  $("#y-up").checked = Boolean(state.frame);
  state.start = preset ? preset.start : null;
  state.goal = preset ? preset.goal : null;
  state.next = "start";
  for (const id of ["start-x", "goal-x"]) $(`#${id}`).max = m.width - 1;
  for (const id of ["start-y", "goal-y"]) $(`#${id}`).max = m.height - 1;
  $$(".panel").forEach(clearPanel);
  pointsChanged();
  const info = $("#map-info");
  info.className = "";
  info.textContent = `${m.width} × ${m.height} cells` + (state.frame ? `, ${state.frame.resolution} m per cell` : ", no frame (cells only)")
    + (preset ? ` (${preset.name})` : "");
  setStatus(preset ? `preset ${preset.name}: start and goal set` : "map loaded: click the start, then the goal");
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
  $("#clearance").addEventListener("change", () => { state.optimum = null; drawAll(); });
  $("#y-up").addEventListener("change", drawAll);
  $("#panels").append(makePanel("mpso"), makePanel("thetastar"));
  $("#add-panel").addEventListener("click", () => {
    const panel = makePanel("mga");
    $("#panels").append(panel);
    draw(panel);
    $(".algorithm", panel).focus();
  });
  $("#plan").addEventListener("click", plan);
  window.addEventListener("resize", drawAll);
  document.body.dataset.ready = "1";
}

init().catch((e) => setStatus(e.status === 401 ? `${e.message}: enter an API key at the top` : e.message, true));
