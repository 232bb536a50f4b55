// A job: its state, attempts and timings, its quality and evaluation, its learning curves
// (drawn as mofql.plots.curve_figure draws them) and its config beside the defaults.

import { ApiError, get } from "./api.js";
import { bus } from "./bus.js";
import { curves, run } from "./charts.js";
import { actions, configSchema } from "./jobs.js";
import { badge, fixed, h, notice, number, progressBar, rate, seconds, when } from "./util.js";

const OUTCOMES = ["target", "captured", "collision", "out_of_bounds", "timeout"];

function facts(job) {
  const item = (name, value) => [h("dt", {}, name), h("dd", {}, value)];
  return h(
    "dl",
    { class: "facts" },
    item("status", [badge(job.status), job.cancel_requested ? " (cancel requested)" : ""]),
    item("progress", progressBar(job.progress)),
    item("global hypervolume", number(job.progress.global_hypervolume, 5)),
    item("attempts", `${job.attempts} (claims by a worker; a resumed or recovered job has more than one)`),
    item("steps", number(job.steps)),
    item("training time", seconds(job.wall_time)),
    item("created", when(job.created_at)),
    item("started", when(job.started_at)),
    item("finished", when(job.finished_at)),
    job.sweep_id ? item("sweep", h("a", { href: `#/sweeps/${job.sweep_id}` }, job.sweep_id)) : null,
    job.error ? item("error", h("pre", { class: "error" }, job.error)) : null,
  );
}

// each claim of the job by a worker (GET /v1/jobs/{id}/attempts)
function attemptsTable(attempts) {
  if (!attempts.length) return h("p", { class: "empty" }, "No worker has claimed it yet.");
  return h(
    "table",
    { id: "attempts", class: "attempts" },
    h("thead", {}, h("tr", {}, ["#", "worker", "from episode", "started", "ended", "result", "error"].map((t) => h("th", {}, t)))),
    h("tbody", {}, attempts.map((a) =>
      h("tr", { dataset: { attempt: a.attempt, result: a.result || "running" } },
        h("td", { class: "num" }, a.attempt), h("td", {}, a.worker_id), h("td", { class: "num" }, number(a.resumed_from)),
        h("td", {}, when(a.started_at)), h("td", {}, when(a.ended_at)), h("td", {}, a.result ? badge(a.result) : "running"),
        h("td", {}, a.error ? h("pre", { class: "error" }, a.error) : "")))),
  );
}

function quality(job, evaluation) {
  const q = job.quality;
  if (!q) return h("p", { class: "empty" }, "The evaluation (200 held-out starts, 28 preferences) is measured once the job has succeeded.");
  const figure = (name, value, better) => h("div", { class: "figure" }, h("strong", {}, value), h("span", {}, name), h("small", {}, better));
  const head = h(
    "div",
    { class: "figures" },
    figure("target only: reached the target", rate(q.target_only_target_rate), "higher is better"),
    figure("obstacle only: hit the obstacle", rate(q.obstacle_only_collision_rate), "lower is better"),
    figure("evade only: captured", rate(q.evade_only_capture_rate), "lower is better"),
    figure("held-out return hypervolume", `${number(q.return_hypervolume, 4)} m³`, "higher is better"),
    // against the planner that knows the model (the evaluation's yardstick); null when the
    // game's planning costs too much, or the job was evaluated before the service measured it
    figure("normalised expected utility", fixed(q.normalised_expected_utility, 3), "of the planner's; higher is better"),
  );
  if (!evaluation) return head;
  const table = h(
    "table",
    { class: "evaluation" },
    h("thead", {}, h("tr", {}, h("th", {}, "preference"), h("th", {}, "θ"), h("th", {}, "φ"), OUTCOMES.map((o) => h("th", {}, o)), h("th", {}, "mean steps"))),
    h("tbody", {}, evaluation.preferences.map((p) =>
      h("tr", {}, h("td", {}, p.preference), h("td", { class: "num" }, p.theta.toFixed(3)), h("td", { class: "num" }, p.phi.toFixed(3)),
        OUTCOMES.map((o) => h("td", { class: "num" }, rate(p.outcome_rates[o] ?? 0))), h("td", { class: "num" }, p.mean_steps.toFixed(0))))),
  );
  return h("div", {}, head, h("details", {}, h("summary", {}, `Every preference (${evaluation.starts} held-out starts each; front hypervolume ${number(evaluation.front.hypervolume, 4)} m³, expected utility ${number(evaluation.front.expected_utility, 4)})`), table));
}

async function configTable(job) {
  const properties = (await configSchema()).properties;
  const rows = Object.entries(job.config).map(([name, value]) => {
    const fallback = properties[name]?.default;
    const differs = fallback !== undefined && JSON.stringify(fallback) !== JSON.stringify(value);
    return h("tr", { class: differs ? "differs" : "" }, h("td", {}, name), h("td", {}, JSON.stringify(value)), h("td", { class: "hint" }, fallback === undefined ? "" : JSON.stringify(fallback)));
  });
  return h("table", { class: "config" }, h("thead", {}, h("tr", {}, h("th", {}, "setting"), h("th", {}, "value"), h("th", {}, "default preset's"))), h("tbody", {}, rows));
}

export function jobPage(main, { id }) {
  const header = h("div", { class: "toolbar" });
  const factsSlot = h("section", { class: "panel" });
  const qualitySlot = h("section", { class: "panel" });
  const chart = h("div", { id: "curves", class: "chart" });
  const configSlot = h("section", { class: "panel" });
  main.append(header, factsSlot, h("section", { class: "panel" }, h("h2", {}, "Quality"), qualitySlot), h("section", { class: "panel" }, h("h2", {}, "Learning curves"), chart), h("section", { class: "panel" }, h("h2", {}, "Config"), configSlot));
  let job = null;
  let evaluation = null;
  const attemptsSlot = h("div", {});
  let shownAttempts = null;

  // while the job trains, its curve is read again (one request of at most 2000 values): at
  // most every 2 s, and less often as the episodes the database averages grow (every 10 s
  // at 20,000 episodes)
  let wait = 2000;
  let timer = null;
  let last = 0;
  const drawCurves = () => {
    clearTimeout(timer);
    timer = setTimeout(drawNow, Math.max(0, last + wait - Date.now()));
  };
  const drawNow = async () => {
    last = Date.now();
    try {
      const r = await run(job);
      wait = Math.max(2000, r.episodes / 2);
      if (!r.hypervolumes.length) {
        chart.replaceChildren(h("p", { class: "empty" }, "No episode yet."));
        return;
      }
      if (chart.querySelector("p.empty")) chart.replaceChildren();
      await curves(chart, [r]);
    } catch (error) {
      notice(`curves: ${error.message}`, "error");
    }
  };

  async function show(next, fresh) {
    const finishedNow = job && job.status !== "succeeded" && next.status === "succeeded";
    job = next;
    header.replaceChildren(h("h1", {}, job.name || job.id), h("small", {}, job.name ? job.id : ""), actions(job, (answer) => {
      if (answer?.deleted) location.hash = "#/";
      else if (answer?.id) show(answer, false);
    }));
    header.dataset.status = job.status;
    factsSlot.replaceChildren(h("h2", {}, "State"), facts(job), h("h3", {}, "Attempts"), attemptsSlot);
    const attemptsKey = `${job.attempts}/${job.status}`;
    if (attemptsKey !== shownAttempts) {  // a claim began or ended: read them again
      shownAttempts = attemptsKey;
      attemptsSlot.replaceChildren(attemptsTable((await get(`jobs/${job.id}/attempts`)).items));
    }
    if (job.status === "succeeded" && (fresh || finishedNow || !evaluation)) {
      try {
        evaluation = await get(`jobs/${job.id}/evaluation`);
      } catch (error) {
        if (!(error instanceof ApiError && error.status === 409)) throw error;
      }
    }
    qualitySlot.replaceChildren(quality(job, evaluation));
    if (fresh) configSlot.replaceChildren(await configTable(job));
    if (job.progress.episode > 0 || fresh) drawCurves();
  }

  async function load() {
    try {
      await show(await get(`jobs/${id}`), true);
    } catch (error) {
      if (error instanceof ApiError && error.status === 404) main.replaceChildren(h("p", { class: "error" }, `No job ${id}.`));
      else if (!(error instanceof ApiError && error.status === 401)) notice(error.message, "error");
    }
  }

  const off = bus.on((kind, event) => {
    if (kind === "ready") load();
    else if (kind === "job" && event.type === "changed" && event.job.id === id && job) show(event.job, false);
    else if (kind === "job" && event.type === "deleted" && event.job_id === id) main.replaceChildren(h("p", { class: "empty" }, `Job ${id} was deleted.`));
  });
  if (bus.ready) load();
  return () => {
    off();
    clearTimeout(timer);
    if (window.Plotly) Plotly.purge(chart);
  };
}
