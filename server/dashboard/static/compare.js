// Compare jobs: pick them, see the config fields in which they differ (a field a row, a
// job a column, as `mofql compare-jobs` prints) and their learning curves overlaid.

import { ApiError, get } from "./api.js";
import { curves, run } from "./charts.js";
import { badge, h, label, notice, when } from "./util.js";

function differences(jobs) {
  const fields = [...new Set(jobs.flatMap((job) => Object.keys(job.config)))].sort();
  return fields.filter((f) => new Set(jobs.map((job) => JSON.stringify(job.config[f] ?? null))).size > 1);
}

export function comparePage(main, { query }) {
  const chosen = (query.get("jobs") || "").split(",").filter(Boolean);
  const picker = h("tbody");
  const diff = h("div", { id: "diff" });
  const chart = h("div", { id: "compare-curves", class: "chart" });
  main.append(
    h("div", { class: "toolbar" }, h("h1", {}, "Compare jobs")),
    h("details", { class: "panel", open: chosen.length ? null : true }, h("summary", {}, "Pick jobs"),
      h("table", { class: "picker" }, h("tbody", {}, picker)),
      h("button", { type: "button", id: "compare-go", onclick: () => {
        const ids = [...picker.querySelectorAll("input:checked")].map((i) => i.value);
        location.hash = `#/compare?jobs=${ids.join(",")}`;
      } }, "compare")),
    h("section", { class: "panel" }, h("h2", {}, "Config differences"), diff),
    h("section", { class: "panel" }, h("h2", {}, "Learning curves"), chart),
  );

  (async () => {
    try {
      const page = await get("jobs?limit=100");
      picker.replaceChildren(...page.items.map((job) =>
        h("tr", {}, h("td", {}, h("input", { type: "checkbox", value: job.id, checked: chosen.includes(job.id), id: `pick-${job.id}` })),
          h("td", {}, h("label", { for: `pick-${job.id}` }, label(job))), h("td", {}, badge(job.status)), h("td", {}, when(job.created_at)))));
      if (!chosen.length) {
        diff.replaceChildren(h("p", { class: "empty" }, "Tick two or more jobs above."));
        return;
      }
      const jobs = await Promise.all(chosen.map((id) => get(`jobs/${id}`)));
      const fields = differences(jobs);
      const labels = jobs.map((job) => label(job));
      diff.replaceChildren(fields.length
        ? h("table", { class: "diff" }, h("thead", {}, h("tr", {}, h("th", {}, "field"), labels.map((l) => h("th", {}, l)))),
          h("tbody", {}, fields.map((f) => h("tr", { dataset: { field: f } }, h("td", {}, f), jobs.map((job) => h("td", {}, JSON.stringify(job.config[f] ?? null)))))))
        : h("p", { class: "empty" }, `The ${jobs.length} jobs have the same config.`));
      await curves(chart, await Promise.all(jobs.map(run)));
    } catch (error) {
      if (!(error instanceof ApiError && error.status === 401)) notice(`compare: ${error.message}`, "error");
    }
  })();
  return () => window.Plotly && Plotly.purge(chart);
}
