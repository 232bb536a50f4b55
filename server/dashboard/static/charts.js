// Learning curves with plotly.js (the plotly package's own bundle, served by the service):
// the series of mofql.plots.curve_figure and compare_figure.

import { ApiError, get } from "./api.js";

const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
export const colour = (i) => COLOURS[i % COLOURS.length];

// The mean of each `window` consecutive values and the index of the last value of each, as
// mofql.plots.moving_mean: [x, y].
export function movingMean(values, window) {
  if (window <= 1 || values.length < window) return [values.map((_, i) => i), values];
  const xs = [];
  const ys = [];
  let sum = 0;
  for (let i = 0; i < values.length; i++) {
    sum += values[i];
    if (i >= window) sum -= values[i - window];
    if (i >= window - 1) {
      xs.push(i);
      ys.push(sum / window);
    }
  }
  return [xs, ys];
}

// Text for Plotly, which reads a subset of HTML in its strings (<b>, <a href>, <br>): a
// name a user gave shows as it is written, its < > & as characters, never as markup.
function plain(text) {
  return text.replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
}

// Values a learning curve draws at most, whatever the episodes (GET /v1/jobs/{id}/curve
// averages consecutive episodes past it, in the database).
const CURVE_POINTS = 2000;

// A job's learning curve data from GET /v1/jobs/{id}/curve: one request, at most
// CURVE_POINTS values; empty before the first episode (the service's 409).
export async function run(job) {
  const label = plain(job.name ? `${job.id} (${job.name})` : job.id);
  let curve;
  try {
    curve = await get(`jobs/${job.id}/curve?points=${CURVE_POINTS}`);
  } catch (error) {
    if (error instanceof ApiError && error.status === 409) return { label, episodes: 0, stride: 1, hypervolumes: [], probes: [] };
    throw error;
  }
  return {
    label,
    episodes: curve.episodes,
    stride: curve.stride,
    hypervolumes: curve.global_hypervolume,
    probes: curve.probes.map((p) => [p.episode, p.probe]),
  };
}

const PANELS = [
  ["global_hypervolume", "Global hypervolume of the learned Q-sets"],
  ["target_only.target", "Probe: target only, reached the target (rate)"],
  ["obstacle_only.collision", "Probe: obstacle only, hit the obstacle (rate)"],
  ["return_hypervolume", "Probe: return hypervolume of the probes (m³)"],
];

// Four panels: the global hypervolume's moving mean (with the raw values when one run is
// drawn), the target-only target rate, the obstacle-only collision rate and the return
// hypervolume of the probes; a colour a run. The moving mean is over one window of
// episodes for every run, a twentieth of the shortest run's, as mofql.plots.compare_figure:
// runs with the same values draw the same curve.
export function curves(element, runs) {
  const traces = [];
  const lengths = runs.filter((r) => r.episodes).map((r) => r.episodes);
  const window = Math.max(1, Math.floor((lengths.length ? Math.min(...lengths) : 0) / 20));
  const smoothing = window > 1 ? `moving mean of ${window} episodes${runs.length > 1 ? ", every job's" : ""}` : "per episode";
  runs.forEach((r, i) => {
    const c = colour(i);
    const group = `run${i}`;
    // value i averages the episodes from i * stride: drawn at their middle
    const episode = (i) => i * r.stride + (r.stride - 1) / 2;
    if (runs.length === 1 && r.hypervolumes.length) {
      traces.push({
        x: r.hypervolumes.map((_, i) => episode(i)), y: r.hypervolumes, name: r.stride > 1 ? `mean of each ${r.stride} episodes` : "per episode", type: "scatter", mode: "lines",
        line: { color: c, width: 1 }, opacity: 0.35, xaxis: "x", yaxis: "y", legendgroup: "raw", hoverinfo: "x+y",
      });
    }
    // a value averages `stride` episodes: the window in values
    const [mx, my] = movingMean(r.hypervolumes, Math.max(1, Math.round(window / r.stride)));
    traces.push({ x: mx.map(episode), y: my, name: r.label, type: "scatter", mode: "lines", line: { color: c }, xaxis: "x", yaxis: "y", legendgroup: group });
    PANELS.slice(1).forEach(([key], p) => {
      traces.push({
        x: r.probes.map(([e]) => e), y: r.probes.map(([, probe]) => probe[key]), name: r.label, type: "scatter",
        mode: r.probes.length <= 60 ? "lines+markers" : "lines", marker: { size: 5 }, line: { color: c },
        xaxis: `x${p + 2}`, yaxis: `y${p + 2}`, legendgroup: group, showlegend: false,
      });
    });
  });
  // ticks as the rest of the page writes numbers: 12,000 episodes, not 12k
  const axis = (title, extra = {}) => ({ title: { text: title, font: { size: 11 } }, automargin: true, exponentformat: "none", separatethousands: true, ...extra });
  const layout = {
    grid: { rows: 2, columns: 2, pattern: "independent", ygap: 0.32, xgap: 0.12 },
    height: 560, margin: { t: 36, r: 16, b: 40, l: 56 }, showlegend: true,
    legend: { orientation: "h", y: -0.14, font: { size: 11 } },
    xaxis: axis("episode"), yaxis: axis("m³"),
    xaxis2: axis("episode", { matches: "x" }), yaxis2: axis("rate", { range: [-0.03, 1.03] }),
    xaxis3: axis("episode", { matches: "x" }), yaxis3: axis("rate", { range: [-0.03, 1.03] }),
    xaxis4: axis("episode", { matches: "x" }), yaxis4: axis("m³"),
    annotations: PANELS.map(([, title], p) => ({
      text: p ? title : `${title} (${smoothing}), m³`, showarrow: false, font: { size: 12 }, xref: `x${p ? p + 1 : ""} domain`, yref: `y${p ? p + 1 : ""} domain`,
      x: 0.5, y: 1.13, xanchor: "center",
    })),
  };
  if (!runs.some((r) => r.probes.length)) {
    for (let p = 2; p <= 4; p++) {
      layout.annotations.push({ text: "no probes yet (or probe_every = 0)", showarrow: false, xref: `x${p} domain`, yref: `y${p} domain`, x: 0.5, y: 0.5 });
    }
  }
  element.dataset.runs = String(runs.length);
  element.dataset.episodes = runs.map((r) => r.episodes).join(",");
  return Plotly.react(element, traces, layout, { displaylogo: false, responsive: true });
}
