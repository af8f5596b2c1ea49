// CSV and JSON downloads of a result.

const cell = (v) => {
  if (v === null || v === undefined) return "";
  const s = typeof v === "object" ? JSON.stringify(v) : String(v);
  return /[",\n]/.test(s) ? `"${s.replaceAll('"', '""')}"` : s;
};

const lines = (header, rows) => [header, ...rows].map((r) => r.map(cell).join(",")).join("\n") + "\n";

/**
 * Columns from a block of equal-length series: 1D arrays become one column, 2D arrays
 * (one row per wheel/span) become name_1..name_k. Arrays of another length are left out.
 */
export function seriesCsv(block, lengthKey) {
  const entries = Object.entries(block).filter(([, v]) => Array.isArray(v));
  const n = (block[lengthKey] || entries[0]?.[1] || []).length;
  const cols = [];
  for (const [name, v] of entries) {
    if (v.length === n && !Array.isArray(v[0])) cols.push([name, v]);
    else if (Array.isArray(v[0]) && v[0].length === n) v.forEach((row, i) => cols.push([`${name}_${i + 1}`, row]));
  }
  const rows = Array.from({ length: n }, (_, i) => cols.map(([, v]) => v[i]));
  return lines(cols.map(([name]) => name), rows);
}

/** One line per evaluated run of a threshold search, with its row's fields and indices. */
export function thresholdCsv(result) {
  const rows = result.rows || [];
  const indexNames = [...new Set(rows.flatMap((r) => (r.evaluated || []).flatMap((e) => Object.keys(e.indices || {}))))];
  const head = ["kind", "pier", "speed_kmh", "transition_length_m", "threshold_mm", "governing", "amplitude_mm", "safe", ...indexNames];
  const out = [];
  for (const r of rows) {
    const fixed = [r.kind, r.pier, r.speed_kmh, r.transition_length_m, r.threshold_mm, r.governing];
    const evals = r.evaluated && r.evaluated.length ? r.evaluated : [{}];
    for (const e of evals) out.push([...fixed, e.amplitude_mm, e.safe, ...indexNames.map((k) => (e.indices || {})[k])]);
  }
  return lines(head, out);
}

/** The CSV of a result of the given kind ("simulation", "mapping", "threshold"). */
export function resultCsv(kind, result) {
  if (kind === "threshold") return thresholdCsv(result);
  if (kind === "simulation" && result.time_histories && result.time_histories.t_s) return seriesCsv(result.time_histories, "t_s");
  if (result.settlement_profile) return seriesCsv(result.settlement_profile, "x_m");
  const wheels = result.per_wheel || [];
  const keys = Object.keys(wheels[0] || {});
  return lines(keys, wheels.map((w) => keys.map((k) => w[k])));
}

export function download(name, text, type) {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}
