// The RideSafe dashboard: wires the form, the job list and the result views together.

import { ApiError, COLLECTIONS, api, getApiKey, report, setApiKey } from "./api.js";
import { download, resultCsv } from "./csv.js";
import { ScenarioForm, clone, getPath } from "./form.js";
import { JobList } from "./jobs.js";
import { labelOf, purgePlots, unitOf } from "./plots.js";
import { renderCompare, renderMapping, renderSimulation, renderThreshold, setSperlingGrades } from "./results.js";
import { Schematic } from "./schematic.js";
import { WhatIf } from "./whatif.js";

const $ = (sel) => document.querySelector(sel);
const SUBMIT_TEXT = { simulation: "Run simulation", threshold: "Start threshold search", mapping: "Compute mapping" };

const state = { examples: [], presets: {}, defaults: null, current: null, results: new Map() };

// ---- examples and presets -----------------------------------------------------------

/** Which endpoint a request belongs to: a search has "base"/"speeds_kmh". */
function modeOf(body, hint) {
  if (hint && /threshold|search/.test(hint)) return "threshold";
  if (hint && /mapping/.test(hint)) return "mapping";
  return body && (body.base || body.speeds_kmh) ? "threshold" : "simulation";
}

/** GET /v1/examples as [{name, title, description, mode, body}], whatever its exact wrapping. */
export function normaliseExamples(data) {
  let list = data;
  if (data && !Array.isArray(data)) {
    list = Array.isArray(data.examples) ? data.examples : Object.entries(data).map(([name, v]) => ({ name, ...v }));
  }
  return (list || []).map((ex, i) => {
    const body = ex.scenario ?? ex.request ?? ex.body ?? ex.search ?? ex.payload ?? ex;
    const hint = [ex.kind, ex.endpoint, ex.type, ex.name].filter(Boolean).join(" ");
    return {
      name: String(ex.name ?? ex.id ?? `example-${i + 1}`),
      title: ex.title ?? ex.label ?? (ex.name ? String(ex.name).replaceAll("_", " ") : `Example ${i + 1}`),
      description: ex.description ?? ex.summary ?? "",
      mode: modeOf(body, hint),
      body,
    };
  });
}

function presetNames(data) {
  if (Array.isArray(data)) return data.map((p) => (typeof p === "string" ? p : p.name ?? p.preset ?? p.id));
  if (data && Array.isArray(data.presets)) return presetNames(data.presets);
  return data && typeof data === "object" ? Object.keys(data) : [];
}

async function loadCatalogue() {
  const presetSel = $("#f-vehicle-preset");
  presetSel.replaceChildren(new Option("default", ""));
  try {
    const presets = await api.presets();
    state.presets = presets && !Array.isArray(presets) ? presets : {};
    for (const name of presetNames(presets)) {
      const opt = new Option(name, name);
      if (state.presets[name]?.source) opt.title = state.presets[name].source;
      presetSel.append(opt);
    }
    buildVehicleParams();
  } catch (err) {
    if (needsKey(err)) return;
    showFormError(`vehicle presets: ${err.message}`);
  }
  const exSel = $("#example-select");
  exSel.replaceChildren(new Option("— default scenario —", ""));
  try {
    state.examples = normaliseExamples(await api.examples());
    for (const ex of state.examples) exSel.append(new Option(`${ex.title}${ex.mode === "threshold" ? " (threshold)" : ""}`, ex.name));
  } catch (err) {
    if (needsKey(err)) return;
    showFormError(`examples: ${err.message}`);
  }
  try {
    state.defaults = await api.defaults();
    for (const sel of document.querySelectorAll(".standard-select")) {
      sel.replaceChildren(new Option("default", ""), ...state.defaults.standards.map((n) => new Option(n, n)));
    }
    // the loaded request's standard, now that its option exists
    $("[data-field='limits.standard']").value = form.scenarioBase.limits?.standard ?? "";
    $("[data-search-field='standard']").value = form.searchBase.standard ?? "";
    form.showDefaults(state.defaults);
    setSperlingGrades(state.defaults.sperling_grades);
    schematic.setDefaults(state.defaults);
    presetPlaceholders();
    whatif.syncFromForm(); // the defaults' speed and transition length
  } catch (err) {
    if (needsKey(err)) return;
    showFormError(`defaults: ${err.message}`);
  }
  try {
    form.setUncertainInputs(await api.uncertainInputs());
  } catch (err) {
    if (needsKey(err)) return;
    showFormError(`uncertain inputs: ${err.message}`);
  }
  presetSel.value = form.scenarioBase.vehicle?.preset ?? ""; // options arrived after the form was filled
  syncJson();
}

function chooseExample(name) {
  const ex = state.examples.find((e) => e.name === name);
  $("#example-note").textContent = ex ? ex.description : "";
  const body = ex ? clone(ex.body) : {};
  setMode(ex ? ex.mode : form.mode, false);
  form.load(body, form.mode);
  presetPlaceholders();
  // the form as the example left it: a job is named after the example only while unchanged
  state.exampleBuilt = ex ? JSON.stringify(form.build()) : null;
}

/**
 * One input per numeric parameter of the presets (vehicle.params.<name>), its placeholder
 * the selected preset's value; a filled input overrides that parameter.
 */
function buildVehicleParams() {
  const box = $("#vehicle-params");
  const names = [...new Set(Object.values(state.presets).flatMap((p) =>
    Object.keys(p).filter((k) => typeof p[k] === "number")))];
  box.replaceChildren(...names.map((name) => {
    const input = document.createElement("input");
    Object.assign(input, { type: "number", step: "any" });
    input.dataset.field = `vehicle.params.${name}`;
    const label = document.createElement("label");
    const unit = unitOf(name);
    label.append(labelOf(name), " ");
    if (unit) label.append(Object.assign(document.createElement("span"), { className: "unit", textContent: unit }));
    label.append(input);
    return label;
  }));
  for (const input of box.querySelectorAll("input")) {
    const v = getPath(form.scenarioBase, input.dataset.field);
    if (v !== undefined) input.value = v;
  }
  presetPlaceholders();
}

function presetPlaceholders() {
  const name = $("#f-vehicle-preset").value || state.defaults?.scenario?.vehicle?.preset || "";
  const preset = state.presets[name] || {};
  for (const input of document.querySelectorAll("#vehicle-params input")) {
    const v = preset[input.dataset.field.split(".").at(-1)];
    input.placeholder = name ? (v === undefined ? "" : String(v)) : "default preset";
  }
}

// ---- form ---------------------------------------------------------------------------

function showFormError(text) {
  const box = $("#form-error");
  box.textContent = text;
  box.hidden = !text;
}

/** A 401: point at the API key field instead of failing quietly. */
function needsKey(err) {
  const keyInput = $("#api-key");
  if (!(err instanceof ApiError) || err.status !== 401) return false;
  keyInput.classList.add("invalid");
  showFormError(getApiKey() ? "The API key was refused: check it (top right) and save again."
    : "This service needs an API key: enter it at the top right and save.");
  keyInput.focus();
  return true;
}

function setMode(mode, notify = true) {
  for (const t of document.querySelectorAll(".tab")) t.classList.toggle("active", t.dataset.mode === mode);
  $("#submit").textContent = SUBMIT_TEXT[mode];
  if (notify) form.setMode(mode);
  else form.mode = mode;
}

function syncJson() {
  $("#json-text").value = JSON.stringify(form.build(), null, 2);
  $("#json-error").textContent = "";
}

function applyJson() {
  try {
    const body = JSON.parse($("#json-text").value);
    form.load(body, body.base || body.speeds_kmh ? "threshold" : form.mode === "threshold" ? "simulation" : form.mode);
    setMode(form.mode, false);
    presetPlaceholders();
  } catch (err) {
    $("#json-error").textContent = `not valid JSON: ${err.message}`;
  }
}

function label(mode, body) {
  const s = mode === "threshold" ? body.base || {} : body;
  const ex = $("#example-select").selectedOptions[0];
  const unchanged = state.exampleBuilt != null && JSON.stringify(body) === state.exampleBuilt;
  const title = ex && ex.value ? (unchanged ? ex.textContent : `${ex.textContent}, edited`) : "custom";
  if (mode === "threshold") return `${title}: ${(body.speeds_kmh || ["default speeds"]).join("/")} km/h`;
  const st = s.settlement || {};
  const settle = st.kind && st.kind !== "none" ? `, ${st.kind}${st.pier ? " " + st.pier : ""} ${st.amplitude_mm ?? ""} mm` : "";
  const speed = s.speed_kmh ?? state.defaults?.scenario?.speed_kmh ?? "default";
  return mode === "mapping" ? `${title}${settle}` : `${title}: ${speed} km/h${settle}`;
}

/** The label a job submitted now would get (the page's tests read it). */
export const currentLabel = () => label(form.mode, form.build());

async function submit(event) {
  event.preventDefault();
  showFormError("");
  form.clearErrors();
  const mode = form.mode;
  const body = form.build();
  const button = $("#submit");
  button.disabled = true;
  try {
    if (mode === "mapping") {
      const result = await api.mapping(body);
      const job = { id: `mapping-${Date.now()}`, kind: "mapping", label: label(mode, body), status: "succeeded", progress: 1 };
      jobs.add(job);
      state.results.set(job.id, result);
      openResult(job);
    } else {
      const created = await api.submit(mode, body);
      const job = { id: created.id, kind: mode, label: label(mode, body), status: created.status || "queued", follow: true };
      for (const j of jobs.jobs) j.follow = false;
      jobs.add(job);
    }
  } catch (err) {
    if (!needsKey(err)) reportSubmitError(err);
  } finally {
    button.disabled = false;
  }
}

function reportSubmitError(err) {
  if (err instanceof ApiError && err.status === 422 && err.fields.length) {
    const rest = form.showErrors(err.fields);
    if (rest.length) showFormError(rest.map((e) => `${e.loc.filter((s) => s !== "body").join(".")}: ${e.msg}`).join("\n"));
  } else {
    showFormError(err.message);
  }
}

// ---- results ------------------------------------------------------------------------

async function openResult(job, partial = false) {
  jobs.select(job.id);
  let result = partial ? job.partial : state.results.get(job.id);
  try {
    if (!result) {
      result = await api.result(job.kind, job.id);
      if (!partial) state.results.set(job.id, result);
    }
  } catch (err) {
    job.note = err.message;
    jobs.render();
    return;
  }
  state.current = { job, result, partial };
  if (job.kind in COLLECTIONS) history.replaceState(null, "", `#/${COLLECTIONS[job.kind]}/${encodeURIComponent(job.id)}`);
  renderCurrent();
}

// ---- a URL per job: #/simulations/ID, #/threshold-searches/ID --------------------------

/** (kind, id) of a job's URL fragment, or null. */
export function jobFromHash(hash) {
  const m = /^#\/([a-z-]+)\/([^/?#]+)$/.exec(hash || "");
  const kind = m && Object.keys(COLLECTIONS).find((k) => COLLECTIONS[k] === m[1]);
  return kind ? { kind, id: decodeURIComponent(m[2]) } : null;
}

/** Open the job the URL names: from the list, or asked of the service and added to it. */
async function openFromHash() {
  const ref = jobFromHash(location.hash);
  if (!ref || state.current?.job.id === ref.id) return;
  let job = jobs.get(ref.id);
  if (!job) {
    try {
      const st = await api.status(ref.kind, ref.id);
      const label = `${ref.kind === "threshold" ? "threshold search" : "simulation"} ${ref.id.slice(0, 8)} (linked)`;
      job = { id: ref.id, kind: ref.kind, label, status: st.status, progress: st.progress ?? 0, follow: true };
      jobs.add(job);
      job = jobs.get(ref.id);
    } catch (err) {
      if (!needsKey(err)) showFormError(`link ${location.hash}: ${err.message}`);
      return;
    }
  }
  if (job.status === "succeeded") openResult(job);
  else job.follow = true; // opened when it ends
}

/** The ticked jobs of the newest ticked one's kind, overlaid in the result panel. */
async function compareTicked() {
  const ticked = jobs.jobs.filter((j) => jobs.compare.has(j.id) && j.status === "succeeded");
  const kind = ticked[0]?.kind;
  const same = ticked.filter((j) => j.kind === kind).reverse(); // in the order submitted
  if (same.length < 2) return;
  const entries = [];
  for (const job of same) {
    let result = state.results.get(job.id);
    if (!result) {
      result = await api.result(job.kind, job.id);
      state.results.set(job.id, result);
    }
    entries.push({ label: `${job.label} (${String(job.id).slice(0, 8)})`, result });
  }
  state.current = { job: { id: `compare-${same.map((j) => j.id).join("-")}`, kind: "compare", label: "Compare" },
    result: { kind, entries }, partial: false };
  renderCurrent();
}

function compareState() {
  const ticked = jobs.jobs.filter((j) => jobs.compare.has(j.id) && j.status === "succeeded");
  const kinds = new Set(ticked.map((j) => j.kind));
  $("#compare").disabled = !(ticked.length >= 2 && kinds.size === 1);
  $("#compare").title = kinds.size > 1 ? "tick jobs of one kind only" : "tick two or more finished jobs of one kind";
}

function renderCurrent() {
  const { job, result, partial } = state.current;
  const panel = $("#result");
  const body = $("#result-body");
  purgePlots(body);
  body.replaceChildren();
  panel.hidden = false;
  panel.dataset.kind = job.kind;
  $("#dl-report").hidden = job.kind === "mapping" || job.kind === "compare" || Boolean(partial);
  $("#result-title").textContent = job.label;
  $("#axis-select").parentElement.hidden = !(job.kind === "simulation" || (job.kind === "compare" && result.kind === "simulation"));
  if (job.kind === "compare") renderCompare(body, result.kind, result.entries, $("#axis-select").value);
  else if (job.kind === "simulation") renderSimulation(body, result, $("#axis-select").value);
  else if (job.kind === "mapping") renderMapping(body, result);
  else renderThreshold(body, result, partial);
  panel.dataset.rendered = job.id;
}

function fileStem() {
  const { job } = state.current;
  return `ridesafe-${job.kind}-${String(job.id).slice(0, 8)}`;
}

// ---- start --------------------------------------------------------------------------

// /readyz is asked again every READY_POLL_MS, so a worker that dies (or comes back)
// shows within seconds; ?ready_ms=N changes it (at least 200 ms).
const READY_POLL_MS = Math.max(200, Number(new URLSearchParams(location.search).get("ready_ms")) || 2000);

function notReadyReason(data) {
  if (!data || typeof data !== "object") return "";
  if (data.broker === false) return ": broker unreachable";
  if (data.workers === 0) return ": no worker";
  return "";
}

async function checkService() {
  const pill = $("#service-state");
  try {
    const r = await api.ready();
    pill.textContent = "service ready";
    pill.className = "pill ok";
    pill.title = JSON.stringify(r);
  } catch (err) {
    pill.textContent = err.status ? `service not ready${notReadyReason(err.body)}` : "service unreachable";
    pill.className = "pill bad";
    pill.title = err.message;
  }
}

async function pollService() {
  await checkService();
  setTimeout(pollService, READY_POLL_MS);
}

const form = new ScenarioForm($("#scenario-form"), {
  onChange: () => { syncJson(); schematic.update(); whatif.syncFromForm(); },
});
const schematic = new Schematic($("#schematic"), form); // redrawn as the form changes
// ?poll_ms=N refreshes the job list faster (default 500 ms, at least 50 ms)
const pollMs = Math.max(50, Number(new URLSearchParams(location.search).get("poll_ms")) || 500);
const jobs = new JobList($("#job-list"), $("#jobs-empty"), {
  pollMs,
  onOpen: (job) => openResult(job, job.status !== "succeeded"),
  onProgress: (job) => {
    const cur = state.current;
    if (cur && cur.partial && cur.job.id === job.id && job.partial) {
      cur.result = job.partial;
      renderCurrent();
    }
  },
  onFinished: (job) => {
    compareState();
    if (job.follow && job.status === "succeeded") openResult(job);
  },
});

for (const tab of document.querySelectorAll(".tab")) tab.addEventListener("click", () => setMode(tab.dataset.mode));
$("#scenario-form").addEventListener("submit", submit);
$("#reset").addEventListener("click", () => { $("#example-select").value = ""; chooseExample(""); });
$("#example-select").addEventListener("change", (e) => chooseExample(e.target.value));
$("#f-vehicle-preset").addEventListener("change", presetPlaceholders);
$("#json-apply").addEventListener("click", applyJson);
$("#jobs-clear").addEventListener("click", () => jobs.clearFinished());
const whatif = new WhatIf($("#whatif"), {
  api, form, defaults: () => state.defaults, pollMs: Math.min(pollMs, 300),
  submitFull: () => $("#scenario-form").requestSubmit(),
});
export const whatIf = whatif; // the page's tests read it

$("#compare").addEventListener("click", () => compareTicked().catch((err) => showFormError(`compare: ${err.message}`)));
jobs.onCompareChange = compareState;
$("#axis-select").addEventListener("change", () => state.current && renderCurrent());
$("#dl-json").addEventListener("click", () => state.current &&
  download(`${fileStem()}.json`, JSON.stringify(state.current.result, null, 2), "application/json"));
$("#dl-csv").addEventListener("click", () => state.current &&
  download(`${fileStem()}.csv`, resultCsv(state.current.job.kind, state.current.result), "text/csv"));
$("#dl-report").addEventListener("click", async () => {
  const cur = state.current;
  if (!cur || cur.job.kind === "mapping" || cur.partial) return;
  // fetched with the API key, opened as a page of its own (print it, or save it as PDF)
  const blob = await report(cur.job.kind, cur.job.id, "html");
  const url = URL.createObjectURL(blob);
  window.open(url, "_blank");
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
});
$("#api-key").value = getApiKey();
$("#key-form").addEventListener("submit", (e) => {
  e.preventDefault();
  setApiKey($("#api-key").value.trim());
  $("#api-key").classList.remove("invalid");
  showFormError("");
  checkService();
  loadCatalogue();
});

setMode("simulation");
form.load({}, "simulation");
pollService();
loadCatalogue();
window.addEventListener("hashchange", openFromHash);
openFromHash();
