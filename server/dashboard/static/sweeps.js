// Sweeps: the list, and a sweep's table of cells with its figure (GET
// /v1/sweeps/{id}/figure.png), live through the job events of its cells.

import { ApiError, blob, del, get, post } from "./api.js";
import { bus } from "./bus.js";
import { badge, fixed, h, notice, number, rate, seconds, throttle, when } from "./util.js";

const value = (v) => (typeof v === "number" ? String(v) : JSON.stringify(v));
// a cell's columns after its swept values: the header, its tooltip, the cell's value, and
// whether it is a number (aligned right)
const COLUMNS = [
  { name: "job", shown: (cell) => h("a", { href: `#/jobs/${cell.job_id}` }, cell.job_id) },
  { name: "status", shown: (cell) => badge(cell.status) },
  { name: "episodes", num: true, shown: (cell) => number(cell.episodes_done) },
  { name: "NEU", num: true, title: "normalised expected utility of the cell's policy (its evaluation): of the planner's, higher is better", shown: (cell) => fixed(cell.quality?.normalised_expected_utility, 3) },
  { name: "target only: target", num: true, title: "share of the held-out starts on which the target-only preference reaches the target (its evaluation)", shown: (cell) => (cell.quality ? rate(cell.quality.target_only_target_rate) : "–") },
  { name: "final global HV (m³)", num: true, title: "global hypervolume of the learned Q-sets after the last episode: what training measures of the Q-values, not how the policy plays", shown: (cell) => number(cell.final_global_hypervolume, 5) },
  { name: "wall time", num: true, title: "time spent training", shown: (cell) => seconds(cell.wall_time) },
];

export function sweepsPage(main) {
  const body = h("tbody");
  main.append(
    h("div", { class: "toolbar" }, h("h1", {}, "Sweeps")),
    h("p", { class: "hint" }, "A sweep is one job per cell of a grid of settings: ", h("code", {}, "mofql sweep create --grid n_rays=5,10 --grid tau=1,5"), " or POST /v1/sweeps."),
    h("table", { class: "sweeps", id: "sweeps" }, h("thead", {}, h("tr", {}, ["sweep", "created", "fields", "cells", "states", "done"].map((t) => h("th", {}, t)))), body),
  );
  const load = throttle(async () => {
    try {
      const page = await get("sweeps?limit=100");
      body.replaceChildren(...page.items.map((sweep) =>
        h("tr", { dataset: { sweepId: sweep.id } },
          h("td", { class: "name" }, h("a", { href: `#/sweeps/${sweep.id}` }, sweep.name || sweep.id), sweep.name ? h("small", {}, sweep.id) : null),
          h("td", {}, when(sweep.created_at)), h("td", {}, sweep.fields.join(", ")), h("td", { class: "num" }, sweep.cells.length),
          h("td", {}, Object.entries(sweep.counts).map(([status, n]) => [badge(status), ` ${n} `])), h("td", {}, sweep.done ? "yes" : "no"))));
      if (!page.items.length) body.append(h("tr", {}, h("td", { colspan: 6, class: "empty" }, "No sweep yet.")));
    } catch (error) {
      if (!(error instanceof ApiError && error.status === 401)) notice(`sweeps: ${error.message}`, "error");
    }
  }, 1500);
  const off = bus.on((kind, event) => {
    if (kind === "ready" || (kind === "job" && (event.type === "deleted" || event.job.sweep_id))) load();
  });
  if (bus.ready) load();
  return off;
}

export function sweepPage(main, { id }) {
  const header = h("div", { class: "toolbar" });
  const table = h("table", { class: "cells", id: "cells" });
  const figure = h("div", { class: "sweep-figure" });
  main.append(header, h("section", { class: "panel" }, h("h2", {}, "Cells"), table), h("section", { class: "panel" }, h("h2", {}, "Figure"), figure));
  let sweep = null;
  let figureUrl = null;
  let succeeded = -1;

  // drawn by the service's figure processes: at most every 5 s, however fast cells succeed
  const drawFigure = throttle(() => drawFigureNow(), 5000);
  async function drawFigureNow() {
    try {
      const file = await blob(`sweeps/${id}/figure.png`);
      if (figureUrl) URL.revokeObjectURL(figureUrl);
      figureUrl = file.url;
      figure.replaceChildren(h("img", { src: file.url, alt: `the figure of sweep ${id}`, id: "sweep-figure" }));
    } catch (error) {
      figure.replaceChildren(h("p", { class: "empty" }, error.message));
    }
  }

  function draw() {
    header.replaceChildren(
      h("h1", {}, sweep.name || sweep.id), h("small", {}, sweep.name ? sweep.id : ""),
      h("span", { class: "counts" }, Object.entries(sweep.counts).map(([status, n]) => [badge(status), ` ${n} `])),
      h("span", { class: "actions" },
        sweep.done ? null : h("button", { type: "button", dataset: { action: "cancel-sweep" }, onclick: async () => {
          try {
            sweep = await post(`sweeps/${id}/cancel`);
            notice(`cancelled the unfinished cells of ${id}`);
            draw();
          } catch (error) {
            notice(error.message, "error");
          }
        } }, "cancel sweep"),
        sweep.done ? h("button", { type: "button", dataset: { action: "delete-sweep" }, onclick: async () => {
          if (!confirm(`Delete ${id} and its ${sweep.cells.length} jobs?`)) return;
          try {
            await del(`sweeps/${id}`);
            location.hash = "#/sweeps";
          } catch (error) {
            notice(error.message, "error");
          }
        } }, "delete sweep") : null,
        h("a", { class: "button", href: `#/compare?jobs=${sweep.cells.map((c) => c.job_id).join(",")}` }, "compare its jobs")),
    );
    table.replaceChildren(
      h("thead", {}, h("tr", {}, sweep.fields.map((f) => h("th", {}, f)), COLUMNS.map((c) => h("th", { title: c.title }, c.name)))),
      h("tbody", {}, sweep.cells.map((cell) =>
        h("tr", { dataset: { jobId: cell.job_id, status: cell.status } },
          sweep.fields.map((f) => h("td", { class: "num" }, value(cell.values[f]))),
          COLUMNS.map((c) => h("td", { class: c.num ? "num" : null, dataset: { column: c.name } }, c.shown(cell)))))),
    );
    const done = sweep.counts.succeeded || 0;
    if (done !== succeeded) {
      succeeded = done;
      drawFigure();
    }
  }

  const load = throttle(async () => {
    try {
      sweep = await get(`sweeps/${id}`);
      draw();
    } catch (error) {
      if (error instanceof ApiError && error.status === 404) main.replaceChildren(h("p", { class: "error" }, `No sweep ${id}.`));
      else if (!(error instanceof ApiError && error.status === 401)) notice(error.message, "error");
    }
  }, 1000);
  const off = bus.on((kind, event) => {
    if (kind === "ready") load();
    else if (kind === "job" && sweep && (event.type === "deleted" ? sweep.cells.some((c) => c.job_id === event.job_id) : event.job.sweep_id === id)) load();
  });
  if (bus.ready) load();
  return () => {
    off();
    if (figureUrl) URL.revokeObjectURL(figureUrl);
  };
}
