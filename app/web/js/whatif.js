// What-if: speed, settlement amplitude and transition length as sliders whose verdict
// updates as they move, from preview runs (solver.fidelity = "preview": the same model on a
// coarser grid, docs/model.md). The sliders follow the form: each change of the form puts
// them back at its values and forgets what was moved. A preview changes only the sliders
// the user moved. Only the newest preview counts: one still running when a slider moves
// again (or the form changes) is cancelled, so a page computes at most one at a time.
// "Run full" puts the moved sliders' values into the form and submits it as a full run.

import { clone, setPath } from "./form.js";
import { indexValue } from "./results.js";

export const SLIDERS = [
  { key: "speed_kmh", path: "speed_kmh", unit: "km/h", min: 160, max: 420, step: 5 },
  { key: "amplitude_mm", path: "settlement.amplitude_mm", unit: "mm", min: 0, max: 60, step: 0.5 },
  { key: "length_m", path: "line.transition.length_m", unit: "m", min: 10, max: 60, step: 1 },
];
const NAMES = {
  wheel_load_reduction_rate: "ΔP/P̄",
  carbody_acc_ms2: "car body, m/s²",
  derailment_coefficient: "derailment coefficient",
  sperling_index: "Sperling",
};
const DEBOUNCE_MS = 250;
const settles = (body) => ["pier", "bending"].includes(body.settlement?.kind);

/** ``value`` to the slider's step (a moved slider's value, as the user chose it). */
export function onStep(slider, value) {
  const digits = String(slider.step).split(".")[1]?.length || 0;
  return Number((Math.round(value / slider.step) * slider.step).toFixed(digits));
}

/** The preview request for ``body`` (a simulation's) with the moved sliders' ``values``
 * (key -> value; the others keep the form's). */
export function previewBody(body, values) {
  const out = clone(body) || {};
  for (const s of SLIDERS) {
    if (values[s.key] == null) continue;
    if (s.key === "amplitude_mm" && !settles(out)) continue;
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
    this.seq = 0; // the newest preview's number: an older one's answers are dropped
    this.pending = null; // {id, seq}: the preview computing on the service
    this.timer = null;
    this.moved = new Set();
    this.inputs = {};
    for (const s of SLIDERS) {
      const input = root.querySelector(`input[data-whatif="${s.key}"]`);
      // any value: a form value off the slider's grid or range is shown as it is
      Object.assign(input, { min: s.min, max: s.max, step: "any" });
      input.addEventListener("input", () => { this.moved.add(s.key); this.showValues(); this.schedule(); });
      this.inputs[s.key] = input;
    }
    root.querySelector("#whatif-full").addEventListener("click", () => this.runFull());
  }

  /** Sliders to the form's values (else the service's defaults); what was moved, and a
   * preview still computing, are dropped: the verdict shown was of another form. */
  syncFromForm() {
    const body = this.form.build();
    const d = (this.defaults() || {}).scenario || {};
    const seen = JSON.stringify([body, d.speed_kmh ?? null]);
    if (seen === this.synced) return; // an input's change event without a new value
    this.synced = seen;
    clearTimeout(this.timer);
    this.seq += 1;
    this.cancelPending();
    this.moved.clear();
    const from = {
      speed_kmh: body.speed_kmh ?? d.speed_kmh,
      amplitude_mm: body.settlement?.amplitude_mm,
      length_m: body.line?.transition?.length_m ?? d.line?.transition?.length_m,
    };
    for (const s of SLIDERS) {
      const input = this.inputs[s.key];
      const v = from[s.key];
      if (typeof v !== "number") continue;
      input.min = Math.min(s.min, v); // widened to hold the form's value
      input.max = Math.max(s.max, v);
      input.value = v;
    }
    this.showValues();
    this.show({ stale: true });
  }

  /** The moved sliders' values, on their steps. */
  values() {
    return Object.fromEntries(SLIDERS.filter((s) => this.moved.has(s.key))
      .map((s) => [s.key, onStep(s, Number(this.inputs[s.key].value))]));
  }

  showValues() {
    const body = this.form.build();
    this.inputs.amplitude_mm.disabled = !settles(body);
    const moved = this.values();
    for (const s of SLIDERS) {
      const out = this.root.querySelector(`output[data-whatif="${s.key}"]`);
      const value = moved[s.key] ?? Number(this.inputs[s.key].value);
      out.textContent = s.key === "amplitude_mm" && !settles(body)
        ? "no settlement in the form" : `${value} ${s.unit}`;
      out.classList.toggle("moved", this.moved.has(s.key));
    }
  }

  /** A slider moved: the verdict shown, and any preview still computing, are of the values
   * before the move; their answers are dropped at once (the computing one is cancelled when
   * the new one is submitted), so the page never shows them as the sliders' verdict. */
  schedule() {
    clearTimeout(this.timer);
    this.seq += 1;
    this.show({ running: true });
    this.timer = setTimeout(() => this.run(), DEBOUNCE_MS);
  }

  cancelPending() {
    const p = this.pending;
    this.pending = null;
    if (p) this.cancel(p.id);
  }

  cancel(id) {
    this.api.cancel("simulation", id).catch((err) => this.note(`preview ${id} not cancelled: ${err.message}`));
  }

  note(text) {
    this.root.querySelector("#whatif-note").textContent = text;
  }

  async run() {
    const seq = ++this.seq;
    this.cancelPending(); // superseded
    this.note("");
    this.show({ running: true });
    const started = performance.now();
    const current = () => seq === this.seq;
    try {
      const created = await this.api.submit("simulation", previewBody(this.form.build(), this.values()));
      if (!current()) { this.cancel(created.id); return; } // superseded while being submitted
      this.pending = { id: created.id, seq };
      for (;;) {
        await new Promise((r) => setTimeout(r, this.pollMs));
        if (!current()) return; // a newer preview took over and cancelled this one
        const st = await this.api.status("simulation", created.id);
        if (!current()) return;
        if (st.status === "succeeded") break;
        if (st.status === "failed" || st.status === "cancelled") {
          this.pending = null;
          this.show({ error: st.error ? `${st.error.code}: ${st.error.message}` : st.status });
          return;
        }
      }
      const result = await this.api.result("simulation", created.id);
      if (!current()) return;
      this.pending = null;
      this.show({ result, seconds: (performance.now() - started) / 1000, id: created.id });
    } catch (err) {
      if (!current()) return;
      const fields = (err.fields || []).map((e) => `${e.loc.filter((x) => x !== "body").join(".")}: ${e.msg}`);
      this.show({ error: fields.length ? fields.join("; ") : err.message });
    }
  }

  show({ running, error, stale, result, seconds, id }) {
    const box = this.root.querySelector("#whatif-verdict");
    const head = box.querySelector(".head");
    const list = box.querySelector("ul");
    box.dataset.job = id || "";
    box.dataset.state = running ? "running" : error ? "error" : stale ? "stale" : "";
    if (running) { head.textContent = "computing preview …"; return; }
    if (error) { head.textContent = `preview failed: ${error}`; list.replaceChildren(); return; }
    if (stale) { head.textContent = "move a slider for a preview verdict of the form"; list.replaceChildren(); return; }
    const fidelity = result.meta?.discretisation?.fidelity || "full";
    const s = result.summary || {};
    const gov = NAMES[s.governing] || s.governing;
    box.dataset.state = s.safe === false ? "unsafe" : "safe";
    box.dataset.fidelity = fidelity;
    head.textContent = `${s.safe === false ? "not safe" : "safe"} · governing ${gov} · ${fidelity} in ${seconds.toFixed(1)} s`;
    list.replaceChildren(...verdictLines(result).map((l) => {
      const li = document.createElement("li");
      li.dataset.index = l.key;
      li.classList.toggle("over", l.utilisation > 100);
      li.classList.toggle("governing", l.governing);
      li.textContent = `${l.name}: ${l.value.toPrecision(3)} of ${l.limit} (${l.utilisation.toFixed(0)} %)`;
      return li;
    }));
  }

  /** The moved sliders' values into the form, then the form's own full-fidelity
   * submission (the preview computing is cancelled as the form changes). */
  runFull() {
    const values = this.values();
    const body = this.form.build();
    for (const s of SLIDERS) {
      if (values[s.key] == null || (s.key === "amplitude_mm" && !settles(body))) continue;
      const input = this.form.form.querySelector(`[data-field="${s.path}"]`);
      if (input) input.value = values[s.key];
    }
    const fidelity = this.form.form.querySelector('[data-field="solver.fidelity"]');
    if (fidelity && fidelity.value === "preview") fidelity.value = "";
    this.form.onChange();
    this.submitFull();
  }
}
