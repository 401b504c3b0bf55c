// Result: state and live progress until done; then the metrics card with guideline grades, the
// interactive Wiggers diagram and PV loop from /timeseries, WSS images when present, downloads.
// A 3D result (its level has 3D outputs) also shows the 3D metrics with the level's stated limits
// and its WSS map above the driver beat's plots.

import { api, downloadFile, follow, imageURL, saveBlob, TERMINAL } from "./api.js";
import {
  announce, clear, displayValue, errorNotice, fmtDuration, fmtTime, gradeBadge, gradeBand, h, labelOf,
  notice, stateBadge, unitOf,
} from "./dom.js";
import { pvLoop, purge, wiggers, WIGGERS_SERIES } from "./plots.js";
import { caseSummary, liveProgress } from "./simulations.js";
import { measuredSummary } from "./newcase.js";

/** Metrics shown first, in this order; the rest follow in the API's order. */
export const KEY_METRICS = [
  "jet_velocity_peak_m_per_s", "tpd_mean_mmHg", "ava_cm2", "tpd_peak_mmHg", "lv_pressure_peak_mmHg",
  "aortic_pressure_systolic_mmHg", "aortic_pressure_diastolic_mmHg", "stroke_volume_mL", "ejection_fraction",
  "cardiac_output_L_per_min", "zva_mmHg_per_mL_per_m2",
];

export function metricsCard(m) {
  const grades = m.grades || {};
  const per = grades.per_metric || {};
  const disagreeing = new Set(grades.disagreeing || []);
  const graded = Object.keys(per);
  const card = h("section", { class: "card metrics", id: "metrics-card", "aria-labelledby": "metrics-title" },
    h("h2", { id: "metrics-title" }, "Metrics and guideline grades"));
  card.append(h("div", { class: "overall" },
    h("span", {}, "Overall grade: "), gradeBadge(grades.overall),
    grades.concordant === false
      ? h("span", { class: "disagree", id: "grades-disagree" }, "⚠ metrics disagree")
      : graded.length ? h("span", { class: "agree" }, "✓ graded metrics agree") : null,
    grades.very_severe ? h("span", { class: "badge grade-severe" }, "very severe") : null,
    grades.low_flow === true ? h("span", { class: "badge warn plain-case" }, "low flow (SVi < 35 mL/m²)") : null));
  if (grades.note) card.append(h("p", { class: "note", id: "grades-note" }, grades.note));
  const gradedList = h("ul", { class: "graded" });
  for (const name of graded) {
    const value = (m.metrics || {})[name];
    gradedList.append(h("li", { class: disagreeing.has(name) ? "disagrees" : "", dataset: { metric: name, grade: per[name] } },
      h("div", { class: "metric-head" },
        h("span", { class: "metric-name" }, labelOf(name)),
        h("span", { class: "metric-value" }, displayValue(name, value), " ", h("span", { class: "unit" }, unitOf(name))),
        h("span", { class: "metric-grade" }, h("span", { class: "grade-word" }, per[name]),
          disagreeing.has(name) ? h("span", { class: "disagree-hint" }, " ⚠ disagrees with overall") : null)),
      gradeBand(per[name], { label: labelOf(name), thresholds: (m.thresholds || {})[name], unit: unitOf(name) })));
  }
  if (graded.length) card.append(gradedList);
  else card.append(h("p", {}, "No metric of this result has a guideline grade."));
  const rest = Object.keys(m.metrics || {}).filter((k) => !per[k]);
  rest.sort((a, b) => {
    const ia = KEY_METRICS.indexOf(a), ib = KEY_METRICS.indexOf(b);
    return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib);
  });
  card.append(h("details", { id: "all-metrics" },
    h("summary", {}, `All metrics (${Object.keys(m.metrics || {}).length})`),
    h("table", { class: "compact metric-table" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Metric"), h("th", { scope: "col" }, "Value"), h("th", { scope: "col" }, "Unit"))),
      h("tbody", {}, rest.map((k) => h("tr", {}, h("th", { scope: "row", title: k }, labelOf(k)),
        h("td", { class: "num" }, displayValue(k, m.metrics[k])), h("td", {}, unitOf(k))))))));
  return card;
}

/** Images drawn in the browser from /timeseries instead (their PNGs are downloads). */
const PLOTTED_IMAGES = new Set(["wiggers_png", "pv_loop_png"]);

/** Every result image of a simulation: the `links` entries named `<name>_png` (wss_aorta_png,
 * wss_leaflets_png, …) other than the Wiggers and PV-loop PNGs. */
export function imageLinks(links) {
  return Object.entries(links || {}).filter(([k, v]) => k.endsWith("_png") && !PLOTTED_IMAGES.has(k) && typeof v === "string");
}

/** "wss_aorta_png" -> "WSS aorta" */
export function imageLabel(name) {
  return labelOf(name.replace(/_png$/, "")).replace(/^Wss\b/, "WSS");
}

/** The 3D metrics of a valve-in-root or left-heart result (those it has), in this order, with their labels
 * and units. */
export const VALVE_3D_METRICS = [
  ["jet_velocity_peak_m_per_s", "Peak jet velocity", "m/s"],
  ["tpd_mean_mmHg", "Mean pressure drop (TPD)", "mmHg"],
  ["tpd_peak_mmHg", "Peak pressure drop (TPD)", "mmHg"],
  ["goa_cm2", "Geometric AVA (orifice of the cusps)", "cm²"],
  ["leaflet_wss_max_Pa", "Leaflet WSS, max", "Pa"],
  ["leaflet_wss_p99_Pa", "Leaflet WSS, 99th percentile", "Pa"],
  ["max_wss_aorta_Pa", "Aortic wall WSS at peak systole, max", "Pa"],
  ["max_wss_leaflets_Pa", "Leaflet WSS at peak systole, max (five leaflets)", "Pa"],
];

/** True when a result comes from a 3D level: its level lists 3D outputs, or it has 3D metrics. */
export function is3D(level, metrics) {
  if (level && (level.outputs || []).some((o) => o === "wss_leaflets" || o === "wss_aorta")) return true;
  return typeof (metrics || {}).leaflet_wss_max_Pa === "number";
}

/** The 3D flow card: the scene's metrics and the level's own statement of its limits. */
export function flow3DCard(m, level) {
  const metrics = m.metrics || {};
  const rows = VALVE_3D_METRICS.filter(([k]) => k in metrics || (k === "goa_cm2" && "ava_cm2" in metrics));
  return h("section", { class: "card", id: "flow3d-card", "aria-labelledby": "flow3d-title" },
    h("h2", { id: "flow3d-title" }, "3D valve flow"),
    h("table", { class: "compact metric-table", id: "flow3d-metrics" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Metric"), h("th", { scope: "col" }, "Value"), h("th", { scope: "col" }, "Unit"))),
      h("tbody", {}, rows.map(([k, label, unit]) => {
        const v = k in metrics ? metrics[k] : metrics.ava_cm2;
        return h("tr", { dataset: { metric: k } }, h("th", { scope: "row", title: k }, label),
          h("td", { class: "num" }, displayValue(k, v)), h("td", {}, unit));
      }))),
    level && level.description
      ? h("p", { class: "help", id: "level-limits" }, h("strong", {}, `${level.name}, its model and limits (GET /v1/fidelities): `), level.description)
      : null);
}

/** WSS maps and any other result image the API links, fetched with the key. */
export function imagesSection(doc, level = null) {
  const images = imageLinks(doc.links);
  const sec = h("section", { class: "card", id: "wss", "aria-labelledby": "wss-title" },
    h("h2", { id: "wss-title" }, images.length && !images.every(([k]) => k.startsWith("wss")) ? "Wall shear stress and other images" : "Wall shear stress"));
  if (!images.length && is3D(level, null)) {
    sec.append(h("p", { class: "help" }, `This ${doc.fidelity} result links no WSS image.`));
    return sec;
  }
  if (!images.length) {
    sec.append(h("p", { class: "help" }, `No WSS maps in this result: the ${doc.fidelity} model has no 3D flow. Ask for the wss_aorta or wss_leaflets outputs with a 3D fidelity.`));
    return sec;
  }
  const grid = h("div", { class: "image-grid", id: "result-images" });
  sec.append(grid);
  for (const [k, href] of images) {
    const label = imageLabel(k);
    const save = h("button", { type: "button", class: "secondary small", id: `dl-${k}`, onclick: async () => {
      try {
        await downloadFile(href, `${doc.id}-${k.replace(/_png$/, "").replace(/_/g, "-")}.png`);
        announce(`${label} downloaded.`);
      } catch (err) {
        save.after(errorNotice(err, `${label} download failed`));
      }
    } }, "Download PNG");
    const fig = h("figure", { dataset: { link: k } }, h("figcaption", {}, label, " ", save));
    grid.append(fig);
    imageURL(href).then((url) => fig.prepend(h("img", { src: url, alt: `${label} map` })))
      .catch((err) => fig.append(errorNotice(err, "Image not available")));
  }
  return sec;
}

function toCSV(series) {
  const keys = ["t_s", ...Object.keys(series).filter((k) => k !== "t_s").sort()];
  const n = (series.t_s || []).length;
  const lines = [keys.join(",")];
  for (let i = 0; i < n; i++) lines.push(keys.map((k) => (series[k] ? series[k][i] : "")).join(","));
  return lines.join("\n") + "\n";
}

function metricsCSV(m) {
  const lines = ["metric,value,unit,grade"];
  const per = (m.grades || {}).per_metric || {};
  for (const [k, v] of Object.entries(m.metrics || {})) lines.push(`${k},${v},${unitOf(k)},${per[k] || ""}`);
  return lines.join("\n") + "\n";
}

export async function renderResult(view, { parts, params }) {
  const id = parts[1];
  const heading = h("h1", {}, `Simulation ${id}`);
  const meta = h("div", { class: "meta", id: "sim-meta" });
  const status = h("section", { class: "card", id: "status-card", "aria-labelledby": "status-title" });
  const body = h("div", { id: "result-body" });
  view.append(heading, meta, status, body);
  if (params.get("reused")) view.insertBefore(notice("info", "An identical simulation already existed, so it was reused (results are content-addressed)."), meta);

  let stop = null;
  let live = null;
  const plots = [];
  let shownResult = false;

  let sim;
  try {
    sim = await api.simulation(id);
  } catch (err) {
    clear(status, errorNotice(err, err.status === 404 ? "No such simulation for this API key" : "The simulation could not be loaded"));
    return null;
  }

  function renderMeta(doc) {
    clear(meta, h("dl", { class: "kv inline" },
      h("dt", {}, "State"), h("dd", { id: "sim-state" }, stateBadge(doc.state)),
      h("dt", {}, "Case"), h("dd", {}, caseSummary(doc.case)),
      h("dt", {}, "Fidelity"), h("dd", {}, doc.fidelity),
      h("dt", {}, "Submitted"), h("dd", {}, fmtTime(doc.timings.created_at)),
      doc.timings.run_s !== null && doc.timings.run_s !== undefined ? [h("dt", {}, "Run time"), h("dd", {}, fmtDuration(doc.timings.run_s))] : null,
      h("dt", {}, "Solver"), h("dd", {}, doc.solver_version)),
    doc.scene ? h("p", { class: "help", id: "plan-reason" }, `Planner: ${doc.scene.reason}`) : null,
    doc.state === "succeeded"
      ? h("p", {}, h("a", { href: `#/compare?ids=${encodeURIComponent(doc.id)}`, id: "compare-with" }, "Compare with other runs…"))
      : null);
  }

  function renderStatus(doc) {
    clear(status);
    status.append(h("h2", { id: "status-title" }, "Status"));
    if (doc.state === "succeeded") {
      status.hidden = true;
      return;
    }
    status.hidden = false;
    if (!TERMINAL.has(doc.state)) {
      live = liveProgress(doc, "result");
      const cancel = h("button", { type: "button", class: "danger", id: "cancel", onclick: async () => {
        cancel.disabled = true;
        try {
          update((await api.cancel(id)).doc);
        } catch (err) {
          status.append(errorNotice(err, "Cancel failed"));
          cancel.disabled = false;
        }
      } }, "Cancel simulation");
      status.append(h("div", { "aria-live": "polite" }, live.box), doc.state === "canceling" ? h("p", {}, "Stopping at the solver's next check…") : h("div", { class: "actions" }, cancel));
    } else if (doc.state === "failed") {
      const e = doc.error || {};
      status.append(notice("error", `The simulation failed${e.kind ? ` (${e.kind} error)` : ""}`,
        `${e.field ? e.field + ": " : ""}${e.message || "no message"}`, h("p", {}, `Attempts: ${doc.attempts}.`)));
    } else if (doc.state === "canceled") {
      status.append(notice("info", "The simulation was canceled.", "Submit the case again to run it."));
    }
  }

  function update(doc) {
    const prev = sim.state;
    sim = doc;
    renderMeta(doc);
    if (prev !== doc.state || !live) renderStatus(doc);
    else if (live) live.update(doc);
    if (prev !== doc.state) announce(`Simulation ${doc.state}.`);
    if (doc.state === "succeeded" && !shownResult) showResult();
  }

  async function showResult() {
    shownResult = true;
    clear(body, h("p", { class: "loading" }, "Loading results…"));
    let m, ts, levels;
    try {
      [m, ts] = await Promise.all([api.metrics(id), api.timeseries(id, { max_points: 2000 })]);
      levels = await api.fidelities().then((f) => f.items, () => []);
    } catch (err) {
      clear(body, errorNotice(err, "The results could not be loaded"));
      return;
    }
    clear(body);
    const level = (levels || []).find((l) => l.name === m.fidelity) || null;
    const threeD = is3D(level, m.metrics);
    const series = ts.series;
    const missing = WIGGERS_SERIES.filter((k) => !series[k]);
    const wigEl = h("div", { class: "plot", id: "wiggers-plot", role: "img", "aria-label": "Wiggers diagram: LA, LV and aortic pressure and LV volume over one beat, valve events marked" });
    const pvEl = h("div", { class: "plot square", id: "pv-plot", role: "img", "aria-label": "LV pressure–volume loop" });
    const events = m.events || {};
    const eventList = Object.entries(events).filter(([, v]) => typeof v === "number")
      .map(([k, v]) => `${labelOf(k)} ${v.toFixed(3)} s`).join(" · ");
    body.append(
      h("div", { class: "result-grid" },
        metricsCard(m),
        h("section", { class: "card", "aria-labelledby": "model-title" },
          h("h2", { id: "model-title" }, "Model"),
          h("p", {}, m.model),
          h("dl", { class: "kv" },
            h("dt", {}, "Fidelity"), h("dd", {}, m.fidelity),
            h("dt", {}, "Solver version"), h("dd", {}, m.solver_version),
            m.convergence && m.convergence.beats ? [h("dt", {}, "Beats to periodic state"), h("dd", {}, m.convergence.beats)] : null,
            m.resolved && typeof m.resolved.blocked_fraction === "number" ? [h("dt", {}, "Blocked fraction (resolved)"), h("dd", {}, m.resolved.blocked_fraction.toFixed(3))] : null,
            m.provenance && m.provenance.git_commit ? [h("dt", {}, "Code"), h("dd", {}, h("code", {}, m.provenance.git_commit.slice(0, 10)))] : null),
          accuracyOf(levels, m.fidelity),
          downloads(m, series))),
      threeD ? h("div", { class: "result-grid even" }, flow3DCard(m, level), imagesSection(sim, level)) : null,
      h("section", { class: "card", "aria-labelledby": "wiggers-title" },
        h("h2", { id: "wiggers-title" }, "Wiggers diagram"),
        h("p", { class: "help" }, `Last beat, ${ts.points} points${ts.original_points !== ts.points ? ` (resampled from ${ts.original_points})` : ""}. Drag to zoom, double-click to reset, hover for values. Valve events: AO/AC aortic opens/closes, MO/MC mitral opens/closes.`),
        threeD ? h("p", { class: "help", id: "driver-note" }, "A 3D level's Wiggers diagram and PV loop are its 0D driver's beat; the 3D scene covers one systole (the card above).") : null,
        missing.length ? notice("info", "Some series are missing from this result", missing.join(", ")) : null,
        wigEl,
        eventList ? h("p", { class: "help", id: "events-text" }, eventList) : null),
      h("div", { class: "result-grid even" },
        h("section", { class: "card", "aria-labelledby": "pv-title" },
          h("h2", { id: "pv-title" }, "Pressure–volume loop"), pvEl),
        threeD ? null : imagesSection(sim)));
    const run = { label: id, series, events };
    try {
      await wiggers(wigEl, [run]);
      await pvLoop(pvEl, [run]);
      plots.push(wigEl, pvEl);
      wigEl.dataset.ready = "1";
      pvEl.dataset.ready = "1";
    } catch (err) {
      wigEl.replaceWith(errorNotice(err, "The plot could not be drawn"));
    }
  }

  function downloads(m, series) {
    const btn = (label, idAttr, fn) => h("button", { type: "button", class: "secondary small", id: idAttr, onclick: async (ev) => {
      const b = ev.currentTarget;
      b.disabled = true;
      try {
        await fn();
        announce(`${label} downloaded.`);
      } catch (err) {
        b.after(errorNotice(err, `${label} failed`));
      } finally {
        b.disabled = false;
      }
    } }, label);
    return h("div", { class: "downloads" },
      h("h3", {}, "Downloads"),
      h("div", { class: "button-row" },
        btn("HDF5 result", "dl-hdf5", () => downloadFile(sim.links.hdf5, `${id}.h5`)),
        btn("Wiggers PNG", "dl-wiggers", () => downloadFile(sim.links.wiggers_png, `${id}-wiggers.png`)),
        btn("PV loop PNG", "dl-pv", () => downloadFile(sim.links.pv_loop_png, `${id}-pv-loop.png`)),
        btn("Time series CSV", "dl-ts-csv", async () => {
          const full = await api.timeseries(id);
          saveBlob(new Blob([toCSV(full.series)], { type: "text/csv" }), `${id}-timeseries.csv`);
        }),
        btn("Metrics CSV", "dl-metrics-csv", async () => saveBlob(new Blob([metricsCSV(m)], { type: "text/csv" }), `${id}-metrics.csv`))));
  }

  /** How accurate this result's model is measured to be (GET /v1/fidelities). */
  function accuracyOf(levels, name) {
    const level = (levels || []).find((l) => l.name === name);
    if (!level) return null;
    return h("details", { id: "model-accuracy" }, h("summary", {}, "Measured cost and accuracy of this model"),
      measuredSummary(level, null));
  }

  renderMeta(sim);
  renderStatus(sim);
  if (sim.state === "succeeded") showResult();
  else if (!TERMINAL.has(sim.state)) stop = follow(id, update);
  const tick = setInterval(() => {
    if (live && !TERMINAL.has(sim.state)) live.update(sim);
  }, 1000);
  return () => {
    if (stop) stop();
    clearInterval(tick);
    plots.forEach(purge);
  };
}
