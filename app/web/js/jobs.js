// The job list: jobs submitted from this browser (kept in localStorage), polled for
// status and progress until they end.

import { api } from "./api.js";

const STORE = "ridesafe.jobs";
const ACTIVE = new Set(["queued", "running"]);
const KIND_LABEL = { simulation: "simulation", threshold: "threshold search", mapping: "mapping" };

export class JobList {
  constructor(listEl, emptyEl, { onOpen, onFinished, onProgress, pollMs = 500 }) {
    this.listEl = listEl;
    this.emptyEl = emptyEl;
    this.onOpen = onOpen;
    this.onFinished = onFinished;
    this.onProgress = onProgress;
    this.pollMs = pollMs;
    this.selected = null;
    this.jobs = this.restore();
    this.render();
    this.timer = null;
    this.schedule();
  }

  restore() {
    try {
      const jobs = JSON.parse(localStorage.getItem(STORE) || "[]");
      return Array.isArray(jobs) ? jobs.filter((j) => j && j.id && j.kind !== "mapping") : [];
    } catch {
      return [];
    }
  }

  save() {
    const keep = this.jobs.filter((j) => j.kind !== "mapping").map(({ partial, ...j }) => j);
    localStorage.setItem(STORE, JSON.stringify(keep.slice(0, 50)));
  }

  add(job) {
    this.jobs.unshift({ progress: 0, status: "queued", created: Date.now(), ...job });
    this.save();
    this.render();
    this.schedule();
  }

  get(id) {
    return this.jobs.find((j) => j.id === id);
  }

  select(id) {
    this.selected = id;
    this.render();
  }

  clearFinished() {
    this.jobs = this.jobs.filter((j) => ACTIVE.has(j.status));
    this.save();
    this.render();
  }

  schedule() {
    if (this.timer === null && this.jobs.some((j) => ACTIVE.has(j.status))) {
      this.timer = setTimeout(() => this.poll(), this.pollMs);
    }
  }

  async poll() {
    this.timer = null;
    const active = this.jobs.filter((j) => ACTIVE.has(j.status));
    await Promise.all(active.map((j) => this.refresh(j)));
    this.save();
    this.render();
    this.schedule();
  }

  async refresh(job) {
    let st;
    try {
      st = await api.status(job.kind, job.id);
    } catch (err) {
      if (err.status === 404) Object.assign(job, { status: "failed", error: { message: "no longer known to the service" } });
      else job.note = err.message; // transient: keep polling
      return;
    }
    const before = job.status;
    const before_p = job.progress;
    job.note = "";
    Object.assign(job, { status: st.status, progress: st.progress ?? job.progress, error: st.error || null });
    if (st.partial) job.partial = st.partial; // a threshold search's rows so far
    if (job.progress !== before_p && this.onProgress) this.onProgress(job, st);
    if (ACTIVE.has(before) && !ACTIVE.has(job.status)) this.onFinished(job);
  }

  async cancel(job) {
    try {
      await api.cancel(job.kind, job.id);
      job.status = "cancelled";
    } catch (err) {
      job.note = err.message;
    }
    this.save();
    this.render();
  }

  item(job) {
    const li = document.createElement("li");
    li.className = "job" + (job.id === this.selected ? " selected" : "");
    li.dataset.id = job.id;
    li.dataset.status = job.status;
    const pct = Math.round(100 * Math.min(1, Math.max(0, Number(job.progress) || 0)));
    li.innerHTML = `
      <span class="label"></span>
      <div class="bar" role="progressbar" aria-valuemin="0" aria-valuemax="100" aria-valuenow="${pct}"><span style="width:${pct}%"></span></div>
      <div class="buttons"></div>
      <span class="meta"></span>
      <span class="state">${job.status} · ${pct} %</span>`;
    li.querySelector(".label").textContent = job.label;
    li.querySelector(".meta").textContent = `${KIND_LABEL[job.kind]} · ${String(job.id).slice(0, 8)}` + (job.note ? ` · ${job.note}` : "");
    const buttons = li.querySelector(".buttons");
    if (job.status === "succeeded" || (job.partial && job.partial.rows?.length && job.status === "running")) {
      const open = document.createElement("button");
      open.type = "button";
      open.className = "small open";
      open.textContent = job.status === "succeeded" ? "Open" : "Partial";
      open.addEventListener("click", (e) => { e.stopPropagation(); this.onOpen(job); });
      buttons.append(open);
    }
    if (ACTIVE.has(job.status) && job.kind !== "mapping") {
      const cancel = document.createElement("button");
      cancel.type = "button";
      cancel.className = "small cancel";
      cancel.textContent = "Cancel";
      cancel.addEventListener("click", (e) => { e.stopPropagation(); this.cancel(job); });
      buttons.append(cancel);
    }
    if (job.error) {
      const err = document.createElement("span");
      err.className = "error";
      const e = job.error;
      err.textContent = typeof e === "object" ? `${e.code ? e.code + ": " : ""}${e.message || JSON.stringify(e)}` : String(e);
      li.append(err);
    }
    li.addEventListener("click", () => job.status === "succeeded" && this.onOpen(job));
    return li;
  }

  render() {
    this.listEl.replaceChildren(...this.jobs.map((j) => this.item(j)));
    this.emptyEl.hidden = this.jobs.length > 0;
  }
}
