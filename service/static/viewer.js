// gridplan viewer: no framework, no CDN; talks to the service's own JSON API.
"use strict";

const state = { map: null, preset: null, start: null, goal: null, algorithms: [], next: "start" };
const $ = (sel, root = document) => root.querySelector(sel);

function setStatus(text, isError = false) {
  const el = $("#status");
  el.textContent = text;
  el.className = isError ? "error" : "";
}

async function api(path, options = {}) {
  const resp = await fetch(path, options);
  const body = resp.headers.get("content-type")?.includes("json") ? await resp.json() : await resp.text();
  if (!resp.ok) throw new Error(body.detail ? `${body.code}: ${body.detail}` : `HTTP ${resp.status}`);
  return body;
}

function cellSize() {
  const m = state.map;
  return Math.max(2, Math.floor(Math.min(560 / m.width, 560 / m.height)));
}

function draw(panel) {
  const m = state.map;
  if (!m) return;
  const s = cellSize();
  const canvas = $("canvas", panel);
  canvas.width = m.width * s;
  canvas.height = m.height * s;
  const g = canvas.getContext("2d");
  g.fillStyle = "#fff";
  g.fillRect(0, 0, canvas.width, canvas.height);
  g.fillStyle = "#333";
  m.grid.forEach((row, y) => row.forEach((v, x) => { if (v) g.fillRect(x * s, y * s, s, s); }));
  const px = ([x, y]) => [(x + 0.5) * s, (y + 0.5) * s];
  const path = panel.path;
  if (path && path.length > 1) {
    g.strokeStyle = "#1565c0";
    g.lineWidth = Math.max(2, s / 5);
    g.beginPath();
    path.forEach((p, i) => { const [a, b] = px(p); if (i) g.lineTo(a, b); else g.moveTo(a, b); });
    g.stroke();
  }
  for (const [pt, colour] of [[state.start, "#2e7d32"], [state.goal, "#c62828"]]) {
    if (!pt) continue;
    const [a, b] = px(pt);
    g.fillStyle = colour;
    g.beginPath();
    g.arc(a, b, Math.max(3, s * 0.35), 0, 2 * Math.PI);
    g.fill();
  }
  canvas.dataset.pathPoints = path ? String(path.length) : "0";
}

function drawAll() { document.querySelectorAll(".panel").forEach(draw); }

function onClick(event) {
  if (!state.map) return;
  const s = cellSize();
  const rect = event.target.getBoundingClientRect();
  const x = Math.min(state.map.width - 1, Math.max(0, Math.floor((event.clientX - rect.left) / s)));
  const y = Math.min(state.map.height - 1, Math.max(0, Math.floor((event.clientY - rect.top) / s)));
  if (state.next === "start") { state.start = [x, y]; state.next = "goal"; }
  else { state.goal = [x, y]; state.next = "start"; }
  document.querySelectorAll(".panel").forEach((p) => { p.path = null; });
  setStatus(`start ${JSON.stringify(state.start)}, goal ${JSON.stringify(state.goal)}`);
  drawAll();
}

function makePanel(index, algorithm) {
  const panel = document.createElement("div");
  panel.className = "panel";
  panel.id = `panel-${index}`;
  const options = state.algorithms.filter((a) => a.available)
    .map((a) => `<option value="${a.name}">${a.name}</option>`).join("");
  panel.innerHTML = `
    <label>Algorithm <select class="algorithm">${options}</select></label>
    <label>Variant <select class="variant"></select></label>
    <canvas width="10" height="10"></canvas>
    <dl>
      <dt>length</dt><dd class="length">–</dd>
      <dt>exact optimum</dt><dd class="optimum">–</dd>
      <dt>ratio</dt><dd class="ratio">–</dd>
      <dt>status</dt><dd class="job-status">–</dd>
      <dt>planning s</dt><dd class="planning">–</dd>
      <dt>total s</dt><dd class="total">–</dd>
    </dl>
    <img class="convergence" alt="convergence plot" hidden>`;
  const algoSel = $(".algorithm", panel);
  algoSel.value = algorithm;
  const fillVariants = () => {
    const info = state.algorithms.find((a) => a.name === algoSel.value);
    $(".variant", panel).innerHTML = (info ? info.variants : [null])
      .map((v) => `<option value="${v ?? ""}">${v ?? "(none)"}</option>`).join("");
    if (info && info.default_variant) $(".variant", panel).value = info.default_variant;
  };
  algoSel.addEventListener("change", fillVariants);
  fillVariants();
  $("canvas", panel).addEventListener("click", onClick);
  return panel;
}

async function loadMap(mapId, preset) {
  state.map = await api(`/maps/${mapId}`);
  state.preset = preset;
  state.start = preset ? preset.start : null;
  state.goal = preset ? preset.goal : null;
  state.next = "start";
  document.querySelectorAll(".panel").forEach((p) => { p.path = null; });
  drawAll();
  setStatus(`map ${state.map.width} x ${state.map.height}` + (preset ? ` (${preset.name})` : ""));
}

async function planOne(panel) {
  const clearance = Number($("#clearance").value) || 0;
  const variant = $(".variant", panel).value || null;
  const body = {
    map: { id: state.map.id }, start: state.start, goal: state.goal,
    algorithm: $(".algorithm", panel).value, variant, clearance,
  };
  const fmt = (v) => (v === null || v === undefined ? "–" : Number(v).toFixed(4));
  try {
    const job = await api("/plan?wait=60", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    const res = job.result || {};
    panel.path = res.path || null;
    $(".length", panel).textContent = fmt(res.length);
    const opt = state.preset && clearance === 0 && samePoints() ? state.preset.exact_length : null;
    $(".optimum", panel).textContent = fmt(opt);
    $(".ratio", panel).textContent = opt && res.length ? (res.length / opt).toFixed(4) : "–";
    $(".job-status", panel).textContent = job.status + (job.error ? ` (${job.error.code})` : "");
    $(".planning", panel).textContent = fmt(job.timings.planning_s);
    $(".total", panel).textContent = fmt(job.timings.total_s);
    const img = $(".convergence", panel);
    img.src = `/jobs/${job.id}/convergence.svg`;
    img.hidden = false;
  } catch (err) {
    panel.path = null;
    $(".job-status", panel).textContent = String(err.message);
  }
  draw(panel);
}

function samePoints() {
  const p = state.preset;
  return p && String(p.start) === String(state.start) && String(p.goal) === String(state.goal);
}

async function plan() {
  if (!state.map || !state.start || !state.goal) { setStatus("pick a map, a start and a goal first", true); return; }
  setStatus("planning…");
  await Promise.all([...document.querySelectorAll(".panel")].map(planOne));
  setStatus("done");
}

async function upload(file) {
  let info;
  if (file.name.endsWith(".map")) {
    info = await api("/maps", {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ format: "movingai", text: await file.text() }),
    });
  } else {
    const form = new FormData();
    form.append("image", file);
    info = await api("/maps/upload", { method: "POST", body: form });
  }
  $("#preset").value = "";
  await loadMap(info.id, null);
}

async function init() {
  const [presets, algorithms] = await Promise.all([api("/presets"), api("/algorithms")]);
  state.algorithms = algorithms;
  const sel = $("#preset");
  sel.innerHTML = `<option value="">(choose)</option>` +
    presets.map((p) => `<option value="${p.name}">${p.name}</option>`).join("");
  sel.addEventListener("change", () => {
    const p = presets.find((q) => q.name === sel.value);
    if (p) loadMap(p.map_id, p).catch((e) => setStatus(e.message, true));
  });
  $("#upload").addEventListener("change", (e) => {
    if (e.target.files[0]) upload(e.target.files[0]).catch((err) => setStatus(err.message, true));
  });
  $("#panels").append(makePanel(0, "mpso"), makePanel(1, "thetastar"));
  $("#plan").addEventListener("click", plan);
  document.body.dataset.ready = "1";
}

init().catch((e) => setStatus(e.message, true));
