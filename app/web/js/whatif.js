// What-if: speed, settlement amplitude and transition length as sliders whose verdict
// updates as they move, from preview runs (solver.fidelity = "preview": the same model on a
// coarser grid, docs/model.md). Only the newest request counts: a preview still running
// when a slider moves again is cancelled, so at most one preview is computing at a time.
// The sliders follow the form (they start from its values each time it changes); "Run
// full" puts the sliders' values into the form and submits it as a full run.

import { clone, setPath } from "./form.js";
import { indexValue } from "./results.js";

export const SLIDERS = [
  { key: "speed_kmh", path: "speed_kmh", label: "Speed", unit: "km/h", min: 160, max: 420, step: 5 },
  { key: "amplitude_mm", path: "settlement.amplitude_mm", label: "Settlement", unit: "mm", min: 0, max: 60, step: 0.5 },
  { key: "length_m", path: "line.transition.length_m", label: "Transition length", unit: "m", min: 10, max: 60, step: 1 },
];
const NAMES = {
  wheel_load_reduction_rate: "ΔP/P̄",
  carbody_acc_ms2: "car body, m/s²",
  derailment_coefficient: "derailment coefficient",
  sperling_index: "Sperling",
};
const DEBOUNCE_MS = 250;

/** The preview request for ``body`` (a simulation's) with the sliders' ``values``. */
export function previewBody(body, values) {
  const out = clone(body) || {};
  for (const s of SLIDERS) {
    if (values[s.key] == null) continue;
    if (s.key === "amplitude_mm" && !["pier", "bending"].includes(out.settlement?.kind)) continue;
    setPath(out, s.path, values[s.key]);
  }
  out.solver = { ...(out.solver || {}), fidelity: "preview" };
  out.outputs = { ...(out.outputs || {}), time_histories: false, s_transform: false, rail_space_time: false };
  return out;
}

/** One line per limit of the verdict (summary.limits): the index's value, the limit and
 * the utilisation; ``key`` the summary's index, ``limit_key`` the limit's name. */
export function verdictLines(result) {
  const s = result.summary || {};
  return Object.entries(s.limits || {})
    .filter(([, limit]) => typeof limit === "number")
    .map(([k, limit]) => [k, limit, ...indexValue(s, k)])
    .filter(([, , , value]) => typeof value === "number")
    .map(([k, limit, key, value]) => ({ key, limit_key: k, name: NAMES[k] || k, value, limit,
                                        utilisation: 100 * value / limit, governing: k === s.governing }));
}

export class WhatIf {
  constructor(root, { api, form, defaults, submitFull, pollMs = 300 }) {
    this.root = root;
    this.api = api;
    this.form = form;
    this.defaults = defaults; // () => GET /v1/defaults (or null)
    this.submitFull = submitFull;
    this.pollMs = pollMs;
    this.seq = 0;
    this.pending = null; // {id, seq}
    this.timer = null;
    this.inputs = {};
    for (const s of SLIDERS) {
      const input = root.querySelector(`input[data-whatif="${s.key}"]`);
      Object.assign(input, { min: s.min, max: s.max, step: s.step });
      input.addEventListener("input", () => { this.showValues(); this.schedule(); });
      this.inputs[s.key] = input;
    }
    root.querySelector("#whatif-full").addEventListener("click", () => this.runFull());
  }

  /** Sliders to the form's values (else the service's defaults). */
  syncFromForm() {
    const body = this.form.build();
    const d = (this.defaults() || {}).scenario || {};
    const from = {
      speed_kmh: body.speed_kmh ?? d.speed_kmh,
      amplitude_mm: body.settlement?.amplitude_mm ?? 0,
      length_m: body.line?.transition?.length_m ?? d.line?.transition?.length_m,
    };
    for (const s of SLIDERS) if (from[s.key] != null) this.inputs[s.key].value = from[s.key];
    this.showValues();
  }

  values() {
    return Object.fromEntries(SLIDERS.map((s) => [s.key, Number(this.inputs[s.key].value)]));
  }

  showValues() {
    const kind = this.form.build().settlement?.kind;
    const settles = ["pier", "bending"].includes(kind);
    this.inputs.amplitude_mm.disabled = !settles;
    for (const s of SLIDERS) {
      const out = this.root.querySelector(`output[data-whatif="${s.key}"]`);
      out.textContent = s.key === "amplitude_mm" && !settles
        ? "no settlement in the form" : `${this.inputs[s.key].value} ${s.unit}`;
    }
  }

  schedule() {
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.run().catch((err) => this.show({ error: err.message })), DEBOUNCE_MS);
  }

  async run() {
    const seq = ++this.seq;
    const previous = this.pending;
    if (previous) this.api.cancel("simulation", previous.id).catch(() => {}); // superseded
    this.show({ running: true });
    const started = performance.now();
    const created = await this.api.submit("simulation", previewBody(this.form.build(), this.values()));
    this.pending = { id: created.id, seq };
    if (seq !== this.seq) { this.api.cancel("simulation", created.id).catch(() => {}); return; }
    for (;;) {
      await new Promise((r) => setTimeout(r, this.pollMs));
      if (seq !== this.seq) return; // a newer preview took over (and cancelled this one)
      const st = await this.api.status("simulation", created.id);
      if (st.status === "succeeded") break;
      if (st.status === "failed" || st.status === "cancelled") {
        this.pending = null;
        this.show({ error: st.error ? `${st.error.code}: ${st.error.message}` : st.status });
        return;
      }
    }
    const result = await this.api.result("simulation", created.id);
    if (seq !== this.seq) return;
    this.pending = null;
    this.show({ result, seconds: (performance.now() - started) / 1000, id: created.id });
  }

  show({ running, error, result, seconds, id }) {
    const box = this.root.querySelector("#whatif-verdict");
    box.dataset.job = id || "";
    box.dataset.state = running ? "running" : error ? "error" : "";
    if (running) { box.querySelector(".head").textContent = "computing preview …"; return; }
    if (error) { box.querySelector(".head").textContent = `preview failed: ${error}`; box.querySelector("ul").replaceChildren(); return; }
    const fidelity = result.meta?.discretisation?.fidelity || "full";
    const s = result.summary || {};
    const gov = NAMES[s.governing] || s.governing;
    box.dataset.state = s.safe === false ? "unsafe" : "safe";
    box.querySelector(".head").textContent =
      `${s.safe === false ? "not safe" : "safe"} · governing ${gov} · ${fidelity} in ${seconds.toFixed(1)} s`;
    box.dataset.fidelity = fidelity;
    box.querySelector("ul").replaceChildren(...verdictLines(result).map((l) => {
      const li = document.createElement("li");
      li.dataset.index = l.key;
      li.classList.toggle("over", l.utilisation > 100);
      li.classList.toggle("governing", l.governing);
      li.textContent = `${l.name}: ${l.value.toPrecision(3)} of ${l.limit} (${l.utilisation.toFixed(0)} %)`;
      return li;
    }));
  }

  /** The sliders' values into the form, then the form's own full-fidelity submission. */
  runFull() {
    const body = this.form.build();
    const values = this.values();
    for (const s of SLIDERS) {
      if (s.key === "amplitude_mm" && !["pier", "bending"].includes(body.settlement?.kind)) continue;
      const input = this.form.form.querySelector(`[data-field="${s.path}"]`);
      if (input) input.value = values[s.key];
    }
    const fidelity = this.form.form.querySelector('[data-field="solver.fidelity"]');
    if (fidelity) fidelity.value = "";
    this.form.onChange();
    this.submitFull();
  }
}
