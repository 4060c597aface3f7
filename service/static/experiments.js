// The experiments panel: start an experiment, follow its progress, and draw each
// configuration's path lengths and planning times as box plots (SVG drawn by hand,
// from the runs in GET /experiments/{id}.csv; no outside request).
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const SVG = "http://www.w3.org/2000/svg";
  let timer = null;

  function el(name, attrs, text) {
    const e = document.createElementNS(SVG, name);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, String(v));
    if (text !== undefined) e.textContent = text;
    return e;
  }

  // Linear-interpolation quantile (as numpy.percentile and the server's statistics).
  function quantile(sorted, p) {
    if (!sorted.length) return null;
    const pos = (sorted.length - 1) * p, lo = Math.floor(pos), hi = Math.ceil(pos);
    return sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo);
  }

  function parseCsv(text) {
    const [head, ...lines] = text.trim().split("\n");
    const cols = head.split(",");
    return lines.map((line) => {
      // params is quoted JSON and may hold commas: split outside quotes only
      const cells = []; let cur = "", q = false;
      for (let i = 0; i < line.length; i++) {
        const c = line[i];
        if (q) { if (c === '"' && line[i + 1] === '"') { cur += '"'; i++; } else if (c === '"') q = false; else cur += c; }
        else if (c === '"') q = true; else if (c === ",") { cells.push(cur); cur = ""; } else cur += c;
      }
      cells.push(cur);
      return Object.fromEntries(cols.map((k, i) => [k, cells[i]]));
    });
  }

  function label(c) {
    const names = { mga: "MGA*", mpso: "MPSO*", astar: "A*", thetastar: "Theta*", exact: "Exact" };
    return (names[c.algorithm] || c.algorithm) + (c.variant ? ` (${c.variant})` : "");
  }

  // Round tick values: 1, 2 or 5 times a power of ten, about `target` of them over lo..hi.
  function niceTicks(lo, hi, target) {
    const raw = (hi - lo) / target;
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((m) => m * mag).find((st) => st >= raw);
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Number(v.toPrecision(12)));
    return out;
  }

  // Log ticks: 1, 2, 5 × powers of ten inside lo..hi (values, not logs).
  function logTicks(lo, hi) {
    const out = [];
    for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++) {
      for (const m of [1, 2, 5]) { const v = m * Math.pow(10, e); if (v >= lo && v <= hi) out.push(Number(v.toPrecision(12))); }
    }
    return out;
  }

  function seconds(v) {
    if (v >= 1) return `${Number(v.toPrecision(3))} s`;
    if (v >= 1e-3) return `${Number((v * 1e3).toPrecision(3))} ms`;
    return `${Number((v * 1e6).toPrecision(3))} µs`;
  }

  // One box plot: boxes are quartiles, whiskers min..max, the line the median. `log`: a log
  // scale (times: milliseconds beside seconds stay readable); a linear scale never goes below 0
  // for values that cannot.
  function boxPlot(title, unit, groups, reference, log = false) {
    const W = 520, H = 240, L = 64, R = 12, T = 28, B = 44;
    const svg = el("svg", { viewBox: `0 0 ${W} ${H}`, width: W, height: H, role: "img", class: "boxplot", "aria-label": title });
    svg.appendChild(el("title", {}, title));
    svg.appendChild(el("text", { x: W / 2, y: 16, "text-anchor": "middle", class: "plot-title" },
      `${title} (${unit}${log ? ", log scale" : ""})`));
    const all = groups.flatMap((g) => g.values).concat(reference == null ? [] : [reference]);
    if (!all.length) {
      svg.appendChild(el("text", { x: W / 2, y: H / 2, "text-anchor": "middle" }, "no data yet"));
      return svg;
    }
    let lo = Math.min(...all), hi = Math.max(...all);
    log = log && lo > 0;
    let y, ticks, tickText;
    if (log) {
      const a = Math.log10(lo) - 0.15, b = Math.log10(hi) + 0.15;
      y = (v) => T + (H - T - B) * (1 - (Math.log10(v) - a) / (b - a));
      ticks = logTicks(Math.pow(10, a), Math.pow(10, b));
      tickText = unit === "s" ? seconds : (v) => String(v);
    } else {
      const pad = (hi - lo) * 0.08 || Math.abs(hi) * 0.05 || 1;
      const floor = all.every((v) => v >= 0) ? 0 : -Infinity;
      lo = Math.max(floor, lo - pad); hi += pad;
      y = (v) => T + (H - T - B) * (1 - (v - lo) / (hi - lo));
      ticks = niceTicks(lo, hi, 4);
      tickText = (v) => String(v);
    }
    svg.appendChild(el("line", { x1: L, y1: T, x2: L, y2: H - B, stroke: "#333" }));
    for (const v of ticks) {
      svg.appendChild(el("line", { x1: L - 4, y1: y(v), x2: W - R, y2: y(v), stroke: "#ddd" }));
      svg.appendChild(el("text", { x: L - 6, y: y(v) + 4, "text-anchor": "end", class: "tick", "data-value": v }, tickText(v)));
    }
    if (reference != null) {
      svg.appendChild(el("line", { x1: L, y1: y(reference), x2: W - R, y2: y(reference), stroke: "#1b5e20", "stroke-dasharray": "6 4", class: "optimum" }));
      svg.appendChild(el("text", { x: W - R, y: y(reference) - 4, "text-anchor": "end", class: "tick" }, "optimum"));
    }
    const step = (W - L - R) / groups.length;
    groups.forEach((g, i) => {
      const cx = L + step * (i + 0.5), bw = Math.min(48, step * 0.5);
      const s = [...g.values].sort((a, b) => a - b);
      svg.appendChild(el("text", { x: cx, y: H - B + 16, "text-anchor": "middle", class: "tick" }, g.label));
      svg.appendChild(el("text", { x: cx, y: H - B + 30, "text-anchor": "middle", class: "tick" }, `${s.length} runs`));
      if (!s.length) return;
      const [mn, q1, md, q3, mx] = [s[0], quantile(s, 0.25), quantile(s, 0.5), quantile(s, 0.75), s[s.length - 1]];
      const box = el("g", { class: "box", "data-config": i, "data-median": md });
      box.appendChild(el("line", { x1: cx, y1: y(mn), x2: cx, y2: y(mx), stroke: "#333" }));
      for (const v of [mn, mx]) box.appendChild(el("line", { x1: cx - bw / 4, y1: y(v), x2: cx + bw / 4, y2: y(v), stroke: "#333" }));
      box.appendChild(el("rect", { x: cx - bw / 2, y: y(q3), width: bw, height: Math.max(1, y(q1) - y(q3)), fill: "#90caf9", stroke: "#0d47a1" }));
      box.appendChild(el("line", { x1: cx - bw / 2, y1: y(md), x2: cx + bw / 2, y2: y(md), stroke: "#0d47a1", "stroke-width": 3, class: "median" }));
      box.appendChild(el("title", {}, `${g.label}: min ${mn.toPrecision(5)}, median ${md.toPrecision(5)}, max ${mx.toPrecision(5)} ${unit}`));
      svg.appendChild(box);
    });
    return svg;
  }

  function fmt(v, unit) { return v == null ? "–" : `${Number(v).toPrecision(4)}${unit ? " " + unit : ""}`; }

  async function show(id) {
    const r = await fetch(`/experiments/${encodeURIComponent(id)}`, withKey({}));
    const body = await r.json();
    if (!r.ok) { $("exp-status").textContent = `error: ${body.detail || body.title}`; return; }
    const p = body.progress;
    $("exp-status").textContent = `experiment ${body.id}: ${body.status}, ${p.done}/${p.total} runs done`;
    const rows = parseCsv(await (await fetch(`/experiments/${encodeURIComponent(id)}.csv`, withKey({}))).text());
    const groups = (key) => body.configurations.map((c, i) => ({
      label: label(c),
      values: rows.filter((x) => x.configuration === String(i) && x[key] !== "" && (key !== "length" || x.status === "succeeded")).map((x) => Number(x[key])),
    }));
    const plots = $("exp-plots");
    plots.replaceChildren(
      boxPlot("Path length", "cells", groups("length"), body.optimum.length),
      boxPlot("Planning time", "s", groups("planning_s"), null, true),
    );
    const table = document.createElement("table");
    table.id = "exp-table";
    table.innerHTML = "<tr><th>configuration</th><th>solved</th><th>min length</th><th>median length</th><th>p95 length</th><th>median ratio</th><th>median time</th></tr>";
    for (const c of body.configurations) {
      const tr = document.createElement("tr");
      for (const v of [label(c), `${c.succeeded}/${c.runs}`, fmt(c.length.min, "cells"), fmt(c.length.median, "cells"), fmt(c.length.p95, "cells"), fmt(c.ratio_to_optimum.median), fmt(c.planning_s.median, "s")]) {
        const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
      }
      table.appendChild(tr);
    }
    plots.appendChild(table);
    $("exp-links").replaceChildren(
      keyedLink(`/experiments/${body.id}.csv`, "CSV", `experiment-${body.id}.csv`),
      document.createTextNode(" · "),
      keyedLink(`/experiments/${body.id}/ompl.log`, "OMPL benchmark log", `experiment-${body.id}.ompl.log`),
    );
    clearTimeout(timer);
    if (body.status === "queued" || body.status === "running") timer = setTimeout(() => show(id), 1000);
  }

  /** A download link that sends the API key: a plain href could not carry the header, so a
   * click fetches the file with it and saves what came back. */
  function keyedLink(href, text, filename) {
    const a = document.createElement("a");
    a.href = href;
    a.textContent = text;
    a.addEventListener("click", async (ev) => {
      if (!apiKey()) return; // no key: the plain link works
      ev.preventDefault();
      const r = await fetch(href, withKey({}));
      if (!r.ok) { $("exp-status").textContent = `error: ${r.status} ${r.statusText} for ${text}`; return; }
      const url = URL.createObjectURL(await r.blob());
      const save = document.createElement("a");
      save.href = url;
      save.download = filename;
      document.body.append(save);
      save.click();
      save.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    });
    return a;
  }

  async function start() {
    let def;
    try { def = JSON.parse($("exp-definition").value); } catch (e) { $("exp-status").textContent = `error: the definition is not JSON (${e.message})`; return; }
    const r = await fetch("/experiments", withKey({ method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(def) }));
    const body = await r.json();
    if (!r.ok) { $("exp-status").textContent = `error: ${body.detail || body.title}`; return; }
    $("exp-id").value = body.id;
    show(body.id);
  }

  document.addEventListener("DOMContentLoaded", () => {
    if (!$("experiments")) return;
    $("exp-start").addEventListener("click", start);
    $("exp-show").addEventListener("click", () => $("exp-id").value && show($("exp-id").value.trim()));
  });
})();
