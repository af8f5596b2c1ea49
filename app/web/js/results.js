// Result views (SPEC §3.2): a simulation's verdict, indices and time histories; a
// mapping's deformation along the line; a threshold search's threshold-speed curves.

import { color, heatmap, labelOf, linePlot, plotBox, tornadoPlot, unitOf } from "./plots.js";

const isNum = (v) => typeof v === "number" && Number.isFinite(v);
const is2D = (v) => Array.isArray(v) && v.length > 0 && Array.isArray(v[0]);

export function fmt(v, digits = 4) {
  if (v === null || v === undefined) return "—";
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (!isNum(v)) return typeof v === "object" ? JSON.stringify(v) : String(v);
  if (v !== 0 && (Math.abs(v) >= 1e5 || Math.abs(v) < 1e-3)) return v.toExponential(3);
  return String(Number(v.toPrecision(digits)));
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function table(headers, rows, id) {
  const t = el("table", id ? { id } : {});
  t.append(el("thead", {}, el("tr", {}, ...headers.map((h) => el("th", {}, h)))));
  const body = el("tbody");
  for (const r of rows) {
    const tr = el("tr");
    for (const cell of r) {
      if (cell && typeof cell === "object" && "text" in cell) tr.append(el("td", { class: cell.cls || "" }, cell.text));
      else tr.append(el("td", {}, cell));
    }
    body.append(tr);
  }
  t.append(body);
  return el("div", { class: "table-wrap" }, t);
}

/**
 * The summary value a limit key refers to: the key itself, else the summary key with the
 * same stem and unit, a maximum first ("carbody_acc_ms2" -> "carbody_acc_max_ms2").
 */
export function indexValue(summary, key) {
  if (isNum(summary[key])) return [key, summary[key]];
  const unit = unitOf(key);
  const stem = key.slice(0, labelOf(key).length); // the name without its unit suffix
  const found = Object.keys(summary).filter((k) => k.startsWith(stem) && unitOf(k) === unit && isNum(summary[k]));
  found.sort((a, b) => Number(b.includes("_max")) - Number(a.includes("_max")));
  return found.length ? [found[0], summary[found[0]]] : [key, undefined];
}

function limitText(limit) {
  if (isNum(limit)) return fmt(limit);
  if (limit && typeof limit === "object") {
    const v = limit.value ?? limit.max ?? limit.limit;
    const op = limit.min !== undefined && limit.max === undefined ? "≥" : "≤";
    return v === undefined && limit.min !== undefined ? `≥ ${fmt(limit.min)}` : `${op} ${fmt(v)}`;
  }
  return fmt(limit);
}

function verdict(summary) {
  const safe = summary.safe !== false;
  const gov = [summary.governing ? `governing index: ${labelOf(summary.governing)}` : "",
    summary.standard ? `limits of ${summary.standard}` : ""].filter(Boolean).join(" · ");
  return el("div", { class: `verdict ${safe ? "safe" : "unsafe"}`, id: "verdict" },
    el("span", { class: "badge" }, safe ? "SAFE" : "NOT SAFE"),
    el("span", {}, gov));
}

/** The result's warnings (strings or {code, message}) as a list under the verdict. */
export function warningList(warnings) {
  const items = (warnings || []).map((w) => (typeof w === "string" ? w : w.message || w.code));
  if (!items.length) return el("span");
  return el("ul", { class: "warnings", id: "result-warnings" }, ...items.map((t) => el("li", {}, t)));
}

/** value / limit in % for an upper limit (null: no numeric limit). */
export function utilisation(value, limit) {
  const lim = isNum(limit) ? limit : limit && typeof limit === "object" ? limit.value ?? limit.max ?? limit.limit : undefined;
  return isNum(value) && isNum(lim) && lim > 0 ? (100 * value) / lim : null;
}

function indexTable(summary) {
  const limits = summary.limits || {};
  const margins = summary.margins || {};
  const keys = [...new Set([...Object.keys(limits), ...Object.keys(margins)])];
  const rows = keys.map((k) => {
    const [vk, value] = indexValue(summary, k);
    const margin = margins[k];
    const ok = isNum(margin) ? margin >= 0 : undefined;
    const unit = unitOf(vk);
    const used = utilisation(value, limits[k]);
    return [
      labelOf(k) + (k === summary.governing ? " (governing)" : ""),
      `${fmt(value)}${unit ? " " + unit : ""}`,
      `${limitText(limits[k])}${unit ? " " + unit : ""}`,
      { text: `${fmt(margin)}${unit && isNum(margin) ? " " + unit : ""}`, cls: ok === undefined ? "" : ok ? "ok" : "bad" },
      { text: used === null ? "—" : `${used.toFixed(1)} %`, cls: used === null ? "" : used <= 100 ? "ok" : "bad" },
    ];
  });
  return table(["index", "value", "limit", "margin", "utilisation (% of limit)"], rows, "index-table");
}

let sperlingGrades = []; // [{max, grade}] from GET /v1/defaults (GB/T 5599 Annex E)

export function setSperlingGrades(grades) {
  sperlingGrades = Array.isArray(grades) ? grades : [];
}

/** The grade of a Sperling index by the grades' upper bounds (max null: no bound). */
export function gradeOf(index, grades = sperlingGrades) {
  const g = grades.find((x) => x.max === null || index <= x.max);
  return g ? g.grade : null;
}

/** The Sperling index against its grades: the result's grade, and the scale it is read on. */
function sperlingCheck(summary) {
  if (!isNum(summary.sperling_index)) return el("span");
  const grade = summary.sperling_grade ?? gradeOf(summary.sperling_index);
  const scale = sperlingGrades.map((g) => (g.max === null ? `above: ${g.grade}` : `≤ ${g.max} ${g.grade}`)).join(" · ");
  const good = grade === "excellent" || grade === "good" || grade === "acceptable";
  return el("p", { class: `sperling ${good ? "ok" : "bad"}`, id: "sperling-grade" },
    `Sperling index ${fmt(summary.sperling_index, 3)}: ${grade ?? "—"}`,
    scale ? el("span", { class: "note" }, ` (grades, GB/T 5599 Annex E: ${scale})`) : "");
}

/** Scalars of obj, with one level of nested objects flattened ("separated by layer: ca mortar"). */
function scalars(obj, skip) {
  const out = [];
  for (const [k, v] of Object.entries(obj)) {
    if (skip.includes(k)) continue;
    if (v && typeof v === "object" && !Array.isArray(v)) {
      for (const [k2, v2] of Object.entries(v)) if (typeof v2 !== "object" || v2 === null) out.push([`${labelOf(k)}: ${k2}`, v2]);
    } else if (!Array.isArray(v)) out.push([k, v]);
  }
  return out;
}

function cards(obj, skip = []) {
  const box = el("div", { class: "cards" });
  for (const [k, v] of scalars(obj, skip)) {
    const unit = unitOf(k);
    box.append(el("div", { class: "card" }, el("div", { class: "k" }, labelOf(k) + (unit ? ` (${unit})` : "")),
      el("div", { class: "v" }, fmt(v))));
  }
  return box;
}

/** The standard's evaluation notes and what was not computed, as a short list. */
function notes(summary) {
  const items = [...(summary.notes || [])];
  for (const [k, v] of Object.entries(summary.not_computed || {})) {
    if (!items.includes(v)) items.push(`${labelOf(k)} not computed: ${v}`);
  }
  const list = el("ul", { class: "notes" }, ...items.map((t) => el("li", {}, t)));
  return items.length ? list : el("span");
}

function perWheelTable(perWheel) {
  const keys = Object.keys(perWheel[0] || {});
  const head = keys.map((k) => (unitOf(k) ? `${labelOf(k)} (${unitOf(k)})` : labelOf(k)));
  return table(head, perWheel.map((w) => keys.map((k) => fmt(w[k]))), "per-wheel-table");
}

// ---- the line's landmarks on position axes ---------------------------------------

/**
 * Plotly shapes and labels at the piers (x = (k-1)·L_span, docs/model.md), the abutment
 * (pier N+1) and the end of the transition zone, from the scenario echo of a result.
 */
export function lineMarks(scenario, within = [-Infinity, Infinity]) {
  const line = scenario && scenario.line;
  const spans = line?.bridge?.spans;
  const span = line?.bridge?.span_length_m;
  if (!isNum(spans) || !isNum(span)) return {};
  const xA = spans * span;
  let marks = Array.from({ length: spans + 1 }, (_, k) => [k * span, k === spans ? "abutment" : `P${k + 1}`]);
  if (isNum(line.transition?.length_m) && line.transition.length_m > 0) {
    marks.push([xA + line.transition.length_m, "transition end"]);
  }
  const [lo, hi] = within;
  marks = marks.filter(([x]) => x >= lo && x <= hi);
  const shapes = marks.map(([x]) => ({ type: "line", xref: "x", yref: "paper", x0: x, x1: x, y0: 0, y1: 1,
    line: { color: "#9aa7b2", width: 1, dash: "dot" }, layer: "below" }));
  const close = 0.12 * ((marks.at(-1)?.[0] ?? 0) - (marks[0]?.[0] ?? 0)); // labels nearer than this stagger
  const annotations = [];
  marks.forEach(([x, text], i) => {
    const prev = annotations[i - 1];
    const yshift = prev && x - prev.x < close && prev.yshift === 0 ? 10 : 0;
    annotations.push({ x, y: 1, xref: "x", yref: "paper", text, showarrow: false, yanchor: "bottom", yshift,
      font: { size: 9, color: "#6b7884" } });
  });
  // the legend moves up, clear of the labels
  const legend = { orientation: "h", x: 0, y: 1.09, yanchor: "bottom", font: { size: 11 } };
  return marks.length ? { shapes, annotations, legend } : {};
}

// ---- time histories ----------------------------------------------------------------

const NAMED_SERIES = {
  wheel_rail_force_kN: ["Wheel–rail force of each wheel", "force", "wheel"],
  carbody_acc_ms2: ["Car-body vertical acceleration", "acceleration", null],
  rail_displacement_under_wheel_mm: ["Rail displacement under each wheel (down +)", "displacement", "wheel"],
  girder_midspan_mm: ["Girder mid-span displacement (down +)", "displacement", "span"],
  carbody_acc_points_ms2: ["Car-body vertical acceleration at points along the body", "acceleration", "point"],
};

const extent = (xs) => xs.reduce(([lo, hi], v) => (isNum(v) ? [Math.min(lo, v), Math.max(hi, v)] : [lo, hi]),
  [Infinity, -Infinity]);

/** Horizontal dashed lines at ±limit (or +limit only), labelled, for a plot's layout. */
export function limitLines(limit, text, both = true) {
  const ys = both ? [limit, -limit] : [limit];
  return {
    shapes: ys.map((y) => ({ type: "line", xref: "paper", yref: "y", x0: 0, x1: 1, y0: y, y1: y,
      line: { color: "#b3261e", width: 1.2, dash: "dash" } })),
    annotations: ys.map((y) => ({ xref: "paper", yref: "y", x: 1, y, xanchor: "right", yanchor: y >= 0 ? "bottom" : "top",
      showarrow: false, text: `${text} ${y >= 0 ? "" : "−"}${fmt(limit)}`, font: { size: 10, color: "#b3261e" } })),
  };
}

/** Merge two layout fragments' shapes and annotations (other keys: b wins). */
function mergeMarks(a, b) {
  return { ...a, ...b, shapes: [...(a.shapes || []), ...(b.shapes || [])],
    annotations: [...(a.annotations || []), ...(b.annotations || [])] };
}

/** ΔP/P̄ of each wheel from its force (kN) and the static wheel load P̄ (kN): (P̄ − P) / P̄. */
export function reductionRate(forcesKN, staticKN) {
  return forcesKN.map((row) => row.map((p) => (isNum(p) ? (staticKN - p) / staticKN : null)));
}

function reductionRatePlot(parent, th, summary, x, xLabel, xKey, marks) {
  const f = th.wheel_rail_force_kN;
  const p0 = summary.static_wheel_load_kN;
  if (!is2D(f) || !isNum(p0) || !(p0 > 0)) return;
  const rows = reductionRate(f, p0);
  const series = rows.map((y, i) => ({ x, y, name: `wheel ${i + 1}` }));
  const limit = summary.limits?.wheel_load_reduction_rate;
  const lines = isNum(limit) ? limitLines(limit, `limit (${summary.standard || "standard"})`, false) : {};
  linePlot(plotBox(parent, "plot-wheel_load_reduction_rate", "Wheel-load reduction rate ΔP/P̄ of each wheel " +
    "(from the recorded force; the index is evaluated by the standard's rules on every step)"),
  series, { x: [xLabel, unitOf(xKey)], y: ["ΔP/P̄", ""] }, mergeMarks(marks, lines));
}

function timeHistoryPlots(parent, th, summary, axis, scenario) {
  const [xKey, xLabel] = axis === "t" ? ["t_s", "time"] : ["x_front_m", "front wheel position"];
  const x = th[xKey] || th.t_s;
  const n = x.length;
  const marks = lineMarks(scenario, extent(x));
  const names = Object.keys(th).filter((k) => !["t_s", "x_front_m"].includes(k));
  names.sort((a, b) => (a in NAMED_SERIES ? 0 : 1) - (b in NAMED_SERIES ? 0 : 1));
  for (const key of names) {
    const v = th[key];
    const rows = is2D(v) ? v : [v];
    if (!Array.isArray(rows[0]) || rows[0].length !== n) continue;
    const [title, yLabel, part] = NAMED_SERIES[key] || [labelOf(key), labelOf(key), "series"];
    const series = rows.map((y, i) => ({ x, y, name: rows.length > 1 || part ? `${part} ${i + 1}` : labelOf(key) }));
    if (key === "wheel_rail_force_kN" && isNum(summary.static_wheel_load_kN)) {
      series.push({ x: [x[0], x[n - 1]], y: [summary.static_wheel_load_kN, summary.static_wheel_load_kN],
        name: "static wheel load", dash: "dash", color: "#888" });
    }
    let extra = axis === "t" ? {} : { ...marks };
    if (unitOf(key) === "mm") extra.yaxis = { title: { text: `${yLabel} (mm, down +)` }, autorange: "reversed" };
    const acc = summary.limits?.carbody_acc_ms2;
    if (key.startsWith("carbody_acc") && isNum(acc)) extra = mergeMarks(extra, limitLines(acc, `limit (${summary.standard || "standard"})`));
    linePlot(plotBox(parent, `plot-${key}`, title), series, { x: [xLabel, unitOf(xKey)], y: [yLabel, unitOf(key)] }, extra);
    if (key === "wheel_rail_force_kN") reductionRatePlot(parent, th, summary, x, xLabel, xKey, axis === "t" ? {} : marks);
  }
}

// ---- along the line (mapping / settlement profile) ------------------------------------

function profilePlots(parent, prof, prefix, marks) {
  const x = prof.x_m;
  if (!Array.isArray(x)) return;
  const defo = Object.keys(prof).filter((k) => k.endsWith("_mm") && Array.isArray(prof[k]));
  if (defo.length) {
    const series = defo.map((k) => ({ x, y: prof[k], name: labelOf(k) }));
    if (Array.isArray(prof.separated)) {
      const xs = x.filter((_, i) => prof.separated[i]);
      if (xs.length) series.push({ x: xs, y: xs.map(() => 0), name: "separated spring", mode: "markers",
        symbol: "line-ns-open", color: "#b3261e", size: 9 });
    }
    linePlot(plotBox(parent, `${prefix}-deformation`, "Settlement-induced deformation along the line (down +)", true),
      series, { x: ["position", "m"], y: ["displacement", "mm"] },
      { ...marks, yaxis: { title: { text: "displacement (mm, down +)" }, autorange: "reversed" } });
  }
  // point forces (N, kN) and line forces (N/m) of springs and interlayers
  const forces = Object.keys(prof).filter((k) => ["N", "kN", "N/m"].includes(unitOf(k)) && Array.isArray(prof[k]));
  for (const k of forces) {
    const what = unitOf(k) === "N/m" ? "line force" : "force";
    const name = labelOf(k).includes("force") ? labelOf(k) : `${labelOf(k)} ${what}`;
    const [y, unit] = inKilo(prof[k], unitOf(k));
    linePlot(plotBox(parent, `${prefix}-${k}`, `${name} along the line (compression +)`, true),
      [{ x, y, name: labelOf(k), mode: "lines" }], { x: ["position", "m"], y: [what, unit] }, marks);
  }
}

/** Forces in N (N/m) as kN (kN/m): a fastener's force reads "12.5 kN", not "12.5k N". */
export function inKilo(values, unit) {
  if (unit !== "N" && unit !== "N/m") return [values, unit];
  return [values.map((v) => (isNum(v) ? v / 1000 : v)), unit === "N" ? "kN" : "kN/m"];
}

// ---- heat maps ---------------------------------------------------------------------

/** A block holding one 2D array and its axes, e.g. {t_s, f_hz, magnitude} or {x_m, t_s, rail_mm}. */
function gridBlock(block) {
  const keys = Object.keys(block || {});
  const zKey = keys.find((k) => is2D(block[k]));
  if (!zKey) return null;
  const axes = keys.filter((k) => k !== zKey && Array.isArray(block[k]) && !is2D(block[k]));
  return { zKey, axes };
}

function spaceTimePlot(parent, block, scenario) {
  const g = gridBlock(block);
  const xKey = g && g.axes.find((k) => unitOf(k) === "m");
  const tKey = g && g.axes.find((k) => unitOf(k) === "s");
  if (!xKey || !tKey) return;
  heatmap(plotBox(parent, "plot-rail-space-time", "Rail displacement in space and time (down +)", true),
    block[xKey], block[tKey], block[g.zKey],
    { x: ["position", "m"], y: ["time", "s"], z: ["rail displacement", unitOf(g.zKey) || "mm"], colorscale: "RdBu",
      zmid: 0, extra: lineMarks(scenario, extent(block[xKey])) });
}

function spectrogramPlot(parent, block) {
  const g = gridBlock(block);
  if (!g || !block.t_s || !block.f_hz) return;
  const f = block.f_hz;
  const z = block[g.zKey];
  const rows = z.length === f.length ? z : z[0].map((_, j) => z.map((r) => r[j])); // (n_f, n_t)
  // The f = 0 row is the signal's mean: kept in the data, left out of the view and colours.
  const skip = f[0] === 0 && f.length > 2 ? 1 : 0;
  const shown = rows.slice(skip);
  const fCut = energyBand(f.slice(skip), shown);
  const zmax = shown.reduce((m, r) => r.reduce((mm, v) => (isNum(v) ? Math.max(mm, v) : mm), m), 0);
  const parts = [fCut ? `shown to ${fmt(fCut, 3)} Hz, 99 % of the energy` : "", skip ? "mean (0 Hz) left out" : ""];
  const note = parts.filter(Boolean).join("; ");
  const { what, unit } = signalOf(block.signal);
  const title = `S-transform of the ${what}${note ? ` (${note}; double-click for all)` : ""}`;
  heatmap(plotBox(parent, "plot-s-transform", title, true), block.t_s, f, rows,
    { x: ["time", "s"], y: ["frequency", "Hz"], z: [`|S| ${labelOf(g.zKey)}`, unit || unitOf(g.zKey)],
      yRange: fCut || skip ? [f[skip], fCut || f.at(-1)] : undefined, zmax: zmax > 0 ? zmax : undefined });
}

/**
 * What an S-transform was computed on, from the result's "signal" ("wheel_rail_force_kN of
 * wheel 1" -> {what: "wheel–rail force of wheel 1", unit: "kN"}); its magnitude has the
 * signal's unit (a pure tone reads its amplitude, solver/stockwell.py).
 */
export function signalOf(signal) {
  if (typeof signal !== "string" || !signal) return { what: "signal", unit: "" };
  const [name, ...rest] = signal.split(" ");
  const unit = unitOf(name);
  const label = labelOf(name).replace("wheel rail", "wheel–rail");
  return { what: [label, ...rest].join(" "), unit };
}

/**
 * The frequency below which 99 % of the spectrogram's energy lies, when that is under half
 * the band (else null: show all). rows: (n_f, n_t).
 */
export function energyBand(f, rows) {
  const e = rows.map((r) => r.reduce((acc, v) => acc + (isNum(v) ? v * v : 0), 0));
  const total = e.reduce((a, b) => a + b, 0);
  if (!(total > 0)) return null;
  let acc = 0;
  for (let i = 0; i < f.length; i += 1) {
    acc += e[i];
    if (acc >= 0.99 * total) {
      const j = Math.min(f.length - 1, Math.max(i + 1, 7)); // keep at least 8 rows in view
      return f[j] < f[0] + 0.5 * (f.at(-1) - f[0]) ? f[j] : null;
    }
  }
  return null;
}

function findSpaceTime(result) {
  const th = result.time_histories || {};
  return result.rail_space_time || th.rail_space_time || result.rail_displacement_space_time || null;
}

// ---- entry points ------------------------------------------------------------------

export function renderSimulation(root, result, axis) {
  const summary = result.summary || {};
  root.append(verdict(summary), warningList(result.warnings ?? result.summary?.warnings), indexTable(summary), sperlingCheck(summary),
    cards(summary, ["safe", "governing", "limits", "margins", "standard", "notes", "not_computed"]), notes(summary));
  if (Array.isArray(result.per_wheel) && result.per_wheel.length) {
    root.append(el("h3", {}, "Per wheel"), perWheelTable(result.per_wheel));
  }
  const plots = el("div", { class: "plots" });
  root.append(plots);
  if (result.time_histories && Array.isArray(result.time_histories.t_s)) {
    timeHistoryPlots(plots, result.time_histories, summary, axis, result.scenario);
  }
  if (result.settlement_profile) {
    const prof = result.settlement_profile;
    profilePlots(plots, prof, "plot-profile", lineMarks(result.scenario, extent(prof.x_m || [])));
  }
  const st = findSpaceTime(result);
  if (st) spaceTimePlot(plots, st, result.scenario);
  if (result.s_transform) spectrogramPlot(plots, result.s_transform);
  if (result.meta) root.append(el("h3", {}, "Run"), cards(result.meta));
}

export function renderMapping(root, result) {
  root.append(cards(result.summary || {}));
  const plots = el("div", { class: "plots" });
  root.append(plots);
  const prof = result.settlement_profile || {};
  profilePlots(plots, prof, "plot-mapping", lineMarks(result.scenario, extent(prof.x_m || [])));
}

export function groupName(row) {
  const kind = row.kind === "pier" && row.pier != null ? `pier ${row.pier}` : row.kind;
  return `${kind}, L = ${row.transition_length_m} m`;
}

// ---- threshold search --------------------------------------------------------------

const CODE_QUANTITY = {
  subgrade_settlement_mm: "subgrade settlement",
  junction_differential_settlement_mm: "differential at the junction",
  junction_angle_rad: "junction angle",
  pier_settlement_mm: "pier settlement",
  adjacent_pier_differential_settlement_mm: "adjacent piers differential",
};

/** "TB 10621-2014" from a clause such as "TB 10621-2014 ch. 6 (subgrade): ...". */
export function codeName(limits) {
  const clause = (limits || []).map((c) => c.clause).find(Boolean) || "";
  const m = clause.match(/^([A-Z]+\/?[A-Z]*\s*[\d.]+-\d{4})/);
  return m ? m[1] : "code";
}

/** A code limit in words: "differential at the junction 5 mm", "junction angle 1/1000". */
export function codeLimitText(quantity, limit) {
  const name = CODE_QUANTITY[quantity] || labelOf(quantity);
  const rad = quantity.endsWith("_rad");
  if (rad && limit > 0 && limit < 0.01) return `${name} 1/${Math.round(1 / limit)}`; // an angle as a slope
  const unit = rad ? "rad" : unitOf(quantity);
  return `${name} ${fmt(limit)}${unit ? " " + unit : ""}`;
}

/**
 * Horizontal lines at the settlement amplitude where each group's shape reaches each code
 * limit (row.code_threshold_mm), one labelled line per distinct amplitude of a group.
 */
export function codeLimitMarks(groups, codeLimits) {
  const code = codeName(codeLimits);
  const limitOf = Object.fromEntries((codeLimits || []).map((c) => [c.quantity, c.limit]));
  const shapes = [];
  const annotations = [];
  [...groups.entries()].forEach(([name, rs], i) => {
    const reached = rs.find((r) => r.code_threshold_mm)?.code_threshold_mm || {};
    const at = new Map();
    for (const [quantity, amp] of Object.entries(reached)) {
      if (!isNum(amp)) continue;
      const key = Number(amp.toPrecision(6));
      const limit = limitOf[quantity];
      let text = isNum(limit) ? codeLimitText(quantity, limit) : labelOf(quantity);
      if (!(unitOf(quantity) === "mm" && isNum(limit) && Math.abs(limit - amp) <= 1e-6 * limit)) text += ` (at ${fmt(amp, 3)} mm)`;
      if (!at.has(key)) at.set(key, []);
      at.get(key).push(text);
    }
    for (const [amp, texts] of at) {
      shapes.push({ type: "line", xref: "paper", yref: "y", x0: 0, x1: 1, y0: amp, y1: amp, layer: "below",
        line: { color: color(i), width: 1, dash: "dot" } });
      annotations.push({ xref: "paper", yref: "y", x: 1, y: amp, xanchor: "right", yanchor: "bottom", showarrow: false,
        text: `${code}: ${texts.join(" · ")}${groups.size > 1 ? ` — ${name}` : ""}`, font: { size: 10, color: color(i) } });
    }
  });
  return { shapes, annotations };
}

function criterionSeries(name, rs, i) {
  const names = [...new Set(rs.flatMap((r) => Object.keys(r.thresholds_by_index || {})))];
  const dashes = ["dash", "dot", "dashdot", "longdash"];
  const symbols = ["square-open", "diamond-open", "triangle-down-open", "star-open"];
  return names.map((k, j) => ({
    x: rs.map((r) => r.speed_kmh), y: rs.map((r) => r.thresholds_by_index?.[k] ?? null),
    name: `${name}: ${labelOf(k)}`, group: name, mode: "lines+markers", dash: dashes[j % dashes.length],
    symbol: symbols[j % symbols.length], color: color(i), size: 8,
    hover: `<b>${name}</b><br>${labelOf(k)} alone: %{y:.3~g} mm<br>speed: %{x} km/h<extra></extra>`,
  }));
}

function bandSeries(name, rs, i) {
  const withBand = rs.filter((r) => r.sensitivity?.band_mm && isNum(r.sensitivity.band_mm.p50));
  if (!withBand.length) return [];
  const b = withBand.map((r) => r.sensitivity.band_mm);
  const n = withBand.map((r) => (r.sensitivity.samples || []).length);
  return [{
    x: withBand.map((r) => r.speed_kmh), y: b.map((q) => q.p50), name: `${name}: sampled band p5–p95`,
    group: name, mode: "markers", symbol: "diamond-tall-open", color: color(i), size: 10,
    errorY: { type: "data", symmetric: false, array: b.map((q) => q.p95 - q.p50), arrayminus: b.map((q) => q.p50 - q.p5),
      color: color(i), thickness: 2, width: 8 },
    text: b.map((q, j) => `p5 ${fmt(q.p5, 3)} · p50 ${fmt(q.p50, 3)} · p95 ${fmt(q.p95, 3)} mm (${n[j]} samples)`),
    hover: `<b>${name}</b>: sampled band<br>%{text}<extra></extra>`,
  }];
}

function valueText(v) {
  return typeof v === "number" ? fmt(v, 3) : String(v);
}

/** A row's tornado entries (complete pairs only); a threshold not reached counts at the bound. */
export function tornadoEntries(row, boundMm) {
  const at = (t) => (isNum(t) ? t : boundMm);
  const what = (t) => (isNum(t) ? `threshold ${fmt(t, 3)} mm` : `no threshold below ${fmt(boundMm)} mm (drawn at it)`);
  return (row.sensitivity?.tornado || []).filter((e) => isNum(e.swing_mm)).map((e) => ({
    label: labelOf(e.parameter), low: at(e.threshold_low_mm), high: at(e.threshold_high_mm),
    lowText: `${valueText(e.low_value)}, ${what(e.threshold_low_mm)}`,
    highText: `${valueText(e.high_value)}, ${what(e.threshold_high_mm)}`,
  }));
}

function tornadoPlots(parent, rows, boundMm) {
  rows.forEach((r, i) => {
    const entries = tornadoEntries(r, boundMm);
    if (!entries.length) return;
    const nominal = isNum(r.sensitivity.nominal_threshold_mm) ? r.sensitivity.nominal_threshold_mm : boundMm;
    const title = `Tornado: ${groupName(r)}, ${fmt(r.speed_kmh)} km/h — threshold with each input at its ends ` +
      `(nominal ${fmt(nominal, 3)} mm, dashed)`;
    const el = plotBox(parent, `plot-tornado-${i}`, title);
    el.style.height = `${Math.max(200, 90 + 34 * entries.length)}px`;
    tornadoPlot(el, entries, nominal, { x: ["settlement threshold", "mm"] });
  });
}

function codeTable(result, groups) {
  const limits = result.code_limits || [];
  if (!limits.length) return el("span");
  const names = [...groups.keys()];
  const firstOf = names.map((n) => groups.get(n).find((r) => r.code_threshold_mm)?.code_threshold_mm || {});
  const head = ["code limit", ...names.map((n) => `${n}: reached at (mm)`), "clause", "source status"];
  const rows = limits.map((c) => [codeLimitText(c.quantity, c.limit), ...firstOf.map((m) => (isNum(m[c.quantity]) ? fmt(m[c.quantity], 3) : "—")),
    { text: c.clause, cls: "text" }, { text: c.status, cls: "text muted" }]);
  return el("div", {}, el("h3", {}, `Code settlement limits (${codeName(limits)}, ballastless track)`),
    el("p", { class: "note" }, "The settlement amplitude at which each row's shape reaches each post-construction limit; " +
      "drawn as dotted lines on the threshold chart. — : the shape does not move that quantity."),
    table(head, rows, "code-table"));
}

function criteriaText(r) {
  const by = r.thresholds_by_index || {};
  const keys = Object.keys(by);
  return keys.length ? keys.map((k) => `${labelOf(k)} ${by[k] == null ? "none below max" : fmt(by[k], 3)}`).join("; ") : "—";
}

function sensitivityText(r) {
  const s = r.sensitivity;
  if (!s) return "—";
  if (s.band_mm) return `${fmt(s.band_mm.p5, 3)} / ${fmt(s.band_mm.p50, 3)} / ${fmt(s.band_mm.p95, 3)}`;
  const top = (s.tornado || []).filter((e) => isNum(e.swing_mm)).slice(0, 2);
  return top.length ? top.map((e) => `${labelOf(e.parameter)} ±${fmt(e.swing_mm, 3)}`).join("; ") : "—";
}

export function renderThreshold(root, result, partial = false) {
  const rows = result.rows || [];
  if (partial) {
    root.append(el("p", { class: "note", id: "partial-note" },
      `Partial result: ${rows.length} row${rows.length === 1 ? "" : "s"} so far; the search is still running.`));
  }
  const groups = new Map();
  for (const r of rows) {
    const g = groupName(r);
    if (!groups.has(g)) groups.set(g, []);
    groups.get(g).push(r);
  }
  const plots = el("div", { class: "plots" });
  root.append(plots);
  const series = [];
  const nG = groups.size;
  [...groups.entries()].forEach(([name, rs], i) => {
    const shift = (i - (nG - 1) / 2) * 1.5; // km/h, so the groups' evaluated points do not overlap
    rs.sort((a, b) => a.speed_kmh - b.speed_kmh);
    series.push({ x: rs.map((r) => r.speed_kmh), y: rs.map((r) => r.threshold_mm), name, group: name,
      mode: "lines+markers", color: color(i), size: 9,
      text: rs.map((r) => (r.governing ? labelOf(r.governing) : "—")),
      hover: `<b>${name}</b><br>threshold: %{y:.3~g} mm (governing: %{text})<br>speed: %{x} km/h<extra></extra>` });
    series.push(...criterionSeries(name, rs, i));
    series.push(...bandSeries(name, rs, i));
    const pts = rs.flatMap((r) => (r.evaluated || []).map((e) => ({ r, e })));
    if (pts.length) {
      series.push({ x: pts.map((p) => p.r.speed_kmh + shift), y: pts.map((p) => p.e.amplitude_mm), group: name,
        name: `${name}: evaluated`, showlegend: false, mode: "markers", color: color(i), size: 6,
        symbol: pts.map((p) => (p.e.safe ? "circle-open" : "x-thin-open")),
        text: pts.map((p) => `speed: ${p.r.speed_kmh} km/h<br>${p.e.safe ? "safe" : "not safe"}<br>` +
          Object.entries(p.e.indices || {}).map(([k, v]) => `${labelOf(k)}: ${fmt(v)} ${unitOf(k)}`).join("<br>")),
        hover: `<b>${name}</b><br>settlement: %{y:.3~g} mm<br>%{text}<extra></extra>` });
    }
  });
  const above = rows.filter((r) => r.threshold_mm == null && isNum(result.max_amplitude_mm));
  if (above.length) {
    series.push({ x: above.map((r) => r.speed_kmh), y: above.map(() => result.max_amplitude_mm), mode: "markers",
      name: `threshold above ${result.max_amplitude_mm} mm (searched up to)`, symbol: "triangle-up", color: "#555", size: 11,
      text: above.map(groupName),
      hover: `<b>%{text}</b><br>speed: %{x} km/h<br>threshold above %{y} mm<extra></extra>` });
  }
  const marks = codeLimitMarks(groups, result.code_limits);
  linePlot(plotBox(plots, "plot-threshold", "Settlement threshold against speed: governing (solid), each criterion " +
    "alone (dashed), sampled band (error bar), code limits (dotted); ○ safe, × not safe: evaluated runs", true),
  series, { x: ["speed", "km/h"], y: ["settlement threshold", "mm"] }, { yaxis: { rangemode: "tozero" }, ...marks });
  tornadoPlots(plots, rows, result.max_amplitude_mm);
  const extra = rows.some((r) => r.threshold_mean_mm != null);
  const band = rows.some((r) => r.sensitivity?.band_mm);
  const tornado = rows.some((r) => r.sensitivity?.tornado);
  const head = ["settlement", "transition (m)", "speed (km/h)", "threshold (mm)", "governing", "each criterion (mm)", "runs"];
  if (extra) head.push("mean (mm)", "p05 (mm)");
  if (band) head.push("band p5 / p50 / p95 (mm)");
  else if (tornado) head.push("largest swings (mm)");
  root.append(el("h3", {}, "Thresholds"), table(head, rows.map((r) => {
    const cells = [r.kind === "pier" ? `pier ${r.pier}` : r.kind, fmt(r.transition_length_m), fmt(r.speed_kmh),
      r.threshold_mm == null ? "none below max" : fmt(r.threshold_mm), r.governing ? labelOf(r.governing) : "—",
      criteriaText(r), (r.evaluated || []).length];
    if (extra) cells.push(fmt(r.threshold_mean_mm), fmt(r.threshold_p05_mm));
    if (band || tornado) cells.push(sensitivityText(r));
    return cells;
  }), "threshold-table"));
  root.append(codeTable(result, groups));
  const warnings = rows.flatMap((r) => (r.warnings || []).map((w) => `${groupName(r)}, ${r.speed_kmh} km/h: ${w}`));
  if (warnings.length) root.append(el("ul", { class: "warnings" }, ...warnings.map((w) => el("li", {}, w))));
}

// ---- compare: two or more runs overlaid ----------------------------------------------

const COMPARE_INDICES = ["safe", "governing", "wheel_load_reduction_rate_max", "carbody_acc_max_ms2", "sperling_index",
  "wheel_rail_force_min_kN", "wheel_rail_force_max_kN", "rail_displacement_max_mm"];

function compareSimulations(root, entries, axis) {
  const head = ["index", ...entries.map((e) => e.label)];
  const rows = COMPARE_INDICES.filter((k) => entries.some((e) => e.result.summary?.[k] !== undefined)).map((k) => {
    const unit = unitOf(k);
    return [labelOf(k) + (unit ? ` (${unit})` : ""), ...entries.map((e) => {
      const v = e.result.summary?.[k];
      return k === "governing" && v ? labelOf(v) : fmt(v);
    })];
  });
  root.append(table(head, rows, "compare-table"));
  const plots = el("div", { class: "plots" });
  root.append(plots);
  const [xKey, xLabel] = axis === "t" ? ["t_s", "time"] : ["x_front_m", "front wheel position"];
  const ths = entries.map((e) => e.result.time_histories || {});
  const overlay = (id, title, pick, yAx) => {
    const series = entries.map((e, i) => ({ x: ths[i][xKey] || ths[i].t_s, y: pick(ths[i]), name: e.label, color: color(i) }))
      .filter((s) => Array.isArray(s.x) && Array.isArray(s.y));
    if (series.length) linePlot(plotBox(plots, id, title), series, { x: [xLabel, unitOf(xKey)], y: yAx });
  };
  overlay("plot-compare-force", "Leading wheel's wheel–rail force (wheel 1)", (th) => th.wheel_rail_force_kN?.[0], ["force", "kN"]);
  overlay("plot-compare-carbody", "Car-body vertical acceleration", (th) => th.carbody_acc_ms2, ["acceleration", "m/s²"]);
  const profiles = entries.map((e, i) => ({ x: e.result.settlement_profile?.x_m, y: e.result.settlement_profile?.rail_mm,
    name: e.label, color: color(i) })).filter((s) => Array.isArray(s.x) && Array.isArray(s.y));
  if (profiles.length) {
    linePlot(plotBox(plots, "plot-compare-profile", "Rail settlement along the line (down +)", true), profiles,
      { x: ["position", "m"], y: ["rail settlement", "mm"] },
      { yaxis: { title: { text: "rail settlement (mm, down +)" }, autorange: "reversed" } });
  }
}

function compareSearches(root, entries) {
  const series = [];
  const dashes = ["solid", "dash", "dot", "dashdot"];
  entries.forEach((e, j) => {
    const groups = new Map();
    for (const r of e.result.rows || []) {
      const g = groupName(r);
      if (!groups.has(g)) groups.set(g, []);
      groups.get(g).push(r);
    }
    [...groups.entries()].forEach(([name, rs], i) => {
      rs.sort((a, b) => a.speed_kmh - b.speed_kmh);
      series.push({ x: rs.map((r) => r.speed_kmh), y: rs.map((r) => r.threshold_mm), name: `${e.label}: ${name}`,
        mode: "lines+markers", color: color(i), dash: dashes[j % dashes.length], size: 8 });
    });
  });
  const plots = el("div", { class: "plots" });
  root.append(plots);
  linePlot(plotBox(plots, "plot-compare-threshold", "Settlement thresholds of the searches (line style: search, colour: case)", true),
    series, { x: ["speed", "km/h"], y: ["settlement threshold", "mm"] }, { yaxis: { rangemode: "tozero" } });
}

/** Overlay the results of jobs of one kind: entries [{label, result}]. */
export function renderCompare(root, kind, entries, axis) {
  root.append(el("p", { class: "note", id: "compare-note" }, `Comparing ${entries.length} ${kind === "threshold" ? "threshold searches" : "simulations"}: ` +
    entries.map((e) => e.label).join(" · ")));
  if (kind === "threshold") compareSearches(root, entries);
  else compareSimulations(root, entries, axis);
}
