// The jobs page: the list, live through the event stream; filters; the submit form; the
// buttons of each job (the routes of the API).

import { ApiError, del, download, get, post } from "./api.js";
import { bus } from "./bus.js";
import { badge, fixed, h, notice, number, progressBar, rate, when } from "./util.js";

const STATUSES = ["queued", "running", "succeeded", "failed", "cancelled"];
const FINISHED = new Set(["succeeded", "failed", "cancelled"]);
// what a terse column header stands for (its tooltip)
const HEADER_TITLES = {
  NEU: "normalised expected utility: of the planner's; higher is better",
  "held-out return HV": "hypervolume (m³) of the mean discounted returns of the 28 preferences on 200 held-out starts, from (-4.5, -2, -3); higher is better",
};
// shown first in the form; every other setting is under "All settings"
const COMMON = ["episodes", "n_rays", "seed", "tau", "gamma", "alpha", "exploration", "preference_measure", "inputs", "probe_every"];

const BOUNDS = new Set(["minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"]);

let schemaPromise = null;
// TrainConfig's JSON schema, from the OpenAPI document the service serves (its bounds this
// server's limits). A bound past 2^53 (a seed's, 2^63 - 1) is read as the exact integer it
// is written as (a BigInt), which a JavaScript number would round.
export function configSchema() {
  const exact = (key, value, context) =>
    BOUNDS.has(key) && Number.isInteger(value) && !Number.isSafeInteger(value) && context?.source ? BigInt(context.source) : value;
  schemaPromise ??= fetch("openapi.json")
    .then((answer) => answer.text())
    .then((text) => JSON.parse(text, exact).components.schemas.TrainConfig);
  return schemaPromise;
}

// A bound as the service has it: an integer whole, with thousands separators.
function bound(value) {
  if (typeof value === "bigint") return value.toLocaleString("en-US");
  return Number.isInteger(value) ? number(value) : String(value);
}

// The buttons of a job, each one of the API's routes; `changed(job)` after one succeeded.
export function actions(job, changed) {
  const act = (name, work) =>
    h("button", {
      type: "button", class: "small", dataset: { action: name, job: job.id },
      onclick: async (event) => {
        event.target.disabled = true;
        try {
          const answer = await work();
          changed?.(answer, name);
        } catch (error) {
          notice(`${name} ${job.id}: ${error.message}`, "error");
        } finally {
          event.target.disabled = false;
        }
      },
    }, name);
  const buttons = [];
  if (!FINISHED.has(job.status)) buttons.push(act("cancel", () => post(`jobs/${job.id}/cancel`)));
  if (job.status === "cancelled" || job.status === "failed") buttons.push(act("resume", () => post(`jobs/${job.id}/resume`)));
  if (job.status === "succeeded") {
    buttons.push(h("a", { class: "button small", href: `#/explore/${job.id}`, dataset: { action: "explore" } }, "explore"));
    buttons.push(act("download", () => download(`policies/${job.id}/download`)));
  } else if (job.status !== "queued" && job.progress.episode > 0) {
    buttons.push(act("checkpoint", () => download(`jobs/${job.id}/checkpoint/policy`)));
  }
  if (FINISHED.has(job.status)) {
    buttons.push(act("delete", async () => {
      if (!confirm(`Delete ${job.id} and all it owns (policy, metrics, checkpoint)?`)) throw new Error("not deleted");
      await del(`jobs/${job.id}`);
      return { deleted: job.id };
    }));
  }
  return h("span", { class: "actions" }, buttons);
}

function row(job, selected, changed) {
  const q = job.quality;
  const check = h("input", { type: "checkbox", title: "compare", checked: selected.has(job.id) });
  check.addEventListener("change", () => (check.checked ? selected.add(job.id) : selected.delete(job.id)));
  return h(
    "tr",
    { dataset: { jobId: job.id, status: job.status, updated: job.updated_at } },
    h("td", {}, check),
    h("td", { class: "name" }, h("a", { href: `#/jobs/${job.id}` }, job.name || job.id), job.name ? h("small", {}, job.id) : null,
      job.sweep_id ? h("small", {}, h("a", { href: `#/sweeps/${job.sweep_id}` }, job.sweep_id)) : null),
    h("td", {}, badge(job.status), job.cancel_requested && !FINISHED.has(job.status) ? h("small", {}, "cancel requested") : null),
    h("td", {}, progressBar(job.progress)),
    h("td", { class: "num" }, number(job.progress.global_hypervolume, 4)),
    h("td", { class: "num", dataset: { quality: "target" } }, q ? rate(q.target_only_target_rate) : "–"),
    h("td", { class: "num" }, q ? rate(q.obstacle_only_collision_rate) : "–"),
    h("td", { class: "num" }, q ? rate(q.evade_only_capture_rate) : "–"),
    h("td", { class: "num" }, q ? number(q.return_hypervolume, 4) : "–"),
    h("td", { class: "num", dataset: { quality: "neu" } }, fixed(q?.normalised_expected_utility, 3)),
    h("td", {}, when(job.created_at)),
    h("td", {}, actions(job, changed)),
  );
}

// The submit form, one field per property of TrainConfig's schema.
function field(name, spec, required = false) {
  const id = `field-${name}`;
  let input;
  const shown = spec.default === undefined ? "" : JSON.stringify(spec.default);
  if (spec.enum) {
    input = h("select", { id, name }, h("option", { value: "" }, `default (${spec.default ?? "–"})`), spec.enum.map((v) => h("option", { value: v }, v)));
  } else {
    const kind = spec.type === "integer" || spec.type === "number" ? "number" : "json";
    input = h("input", { id, name, type: "text", inputmode: kind === "number" ? "decimal" : null, placeholder: shown, autocomplete: "off", required, dataset: { kind } });
  }
  const bounds = [];
  if (spec.minimum !== undefined) bounds.push(`≥ ${bound(spec.minimum)}`);
  if (spec.exclusiveMinimum !== undefined) bounds.push(`> ${bound(spec.exclusiveMinimum)}`);
  if (spec.maximum !== undefined) bounds.push(`≤ ${bound(spec.maximum)}`);
  if (spec.exclusiveMaximum !== undefined) bounds.push(`< ${bound(spec.exclusiveMaximum)}`);
  return h(
    "div",
    { class: "field", dataset: { field: name } },
    h("label", { for: id }, name),
    input,
    h("small", { class: "hint" }, spec.description || "", bounds.length ? ` (${bounds.join(", ")})` : ""),
    h("small", { class: "error", role: "alert" }),
  );
}

function value(input) {
  const text = input.value.trim();
  if (text === "") return undefined;
  if (input.tagName === "SELECT") return text;
  if (input.dataset.kind === "number") {
    // an integer past 2^53 (a seed may be up to 2^63 - 1) goes as the digits typed, which
    // a JavaScript number would round
    if (/^-?\d+$/.test(text) && !Number.isSafeInteger(Number(text))) return JSON.rawJSON?.(text) ?? text;
    return !Number.isNaN(Number(text)) ? Number(text) : text;
  }
  try {
    return JSON.parse(text);
  } catch {
    return text; // the API says what is wrong with it, at the field
  }
}

async function submitForm(onSubmitted) {
  const schema = await configSchema();
  const properties = schema.properties;
  const other = Object.keys(properties).filter((name) => !COMMON.includes(name));
  const formError = h("p", { class: "error form-error", role: "alert" });
  const form = h(
    "form",
    { id: "submit-form", class: "job-form", novalidate: true },
    h("div", { class: "grid" },
      h("div", { class: "field", dataset: { field: "name" } }, h("label", { for: "field-name" }, "name"), h("input", { id: "field-name", name: "name", type: "text", placeholder: "optional" }), h("small", { class: "hint" }, "a name for the list"), h("small", { class: "error" })),
      h("div", { class: "field", dataset: { field: "preset" } }, h("label", { for: "field-preset" }, "preset"), h("select", { id: "field-preset", name: "preset" }, h("option", { value: "default" }, "default"), h("option", { value: "paper" }, "paper")), h("small", { class: "hint" }, "the defaults the config starts from (the placeholders are the default preset's)"), h("small", { class: "error" })),
      COMMON.filter((n) => properties[n]).map((n) => field(n, properties[n])),
    ),
    h("details", {}, h("summary", {}, `All settings (${other.length} more)`), h("div", { class: "grid" }, other.map((n) => field(n, properties[n])))),
    formError,
    h("button", { type: "submit" }, "Submit job"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    for (const f of form.querySelectorAll(".field")) {
      f.classList.remove("invalid");
      f.querySelector(".error").textContent = "";
    }
    formError.textContent = "";
    const config = {};
    for (const input of form.querySelectorAll("[name]")) {
      if (input.name === "name" || input.name === "preset") continue;
      const v = value(input);
      if (v !== undefined) config[input.name] = v;
    }
    const body = { config, preset: form.elements.preset.value };
    const name = form.elements.name.value.trim();
    if (name) body.name = name;
    try {
      const job = await post("jobs", body);
      notice(`submitted ${job.id}`);
      onSubmitted(job);
    } catch (error) {
      if (!(error instanceof ApiError)) throw error;
      const errors = error.problem.errors || [];
      const unplaced = [];
      for (const e of errors) {
        const path = e.field.replace(/^body\./, "").split(".");
        const key = path[0] === "config" && path.length > 1 ? path[1] : path[0];
        const target = form.querySelector(`.field[data-field="${CSS.escape(key)}"]`);
        if (target && key !== "config") {
          target.classList.add("invalid");
          target.querySelector(".error").textContent = e.message;
          target.closest("details")?.setAttribute("open", "");
        } else unplaced.push(e.message);
      }
      formError.textContent = [error.problem.detail, ...unplaced].join(": ");
    }
  });
  return form;
}

export function jobsPage(main, { query }) {
  const selected = new Set();
  const jobs = new Map();
  let status = query.get("status") || "";
  let nameFilter = query.get("name") || "";
  let cursor = null;
  let loaded = false;
  let pending = [];

  const body = h("tbody");
  const more = h("button", { type: "button", hidden: true, onclick: () => load(true) }, "more");
  const statusSelect = h("select", { id: "status-filter", "aria-label": "status" }, h("option", { value: "" }, "every status"), STATUSES.map((s) => h("option", { value: s, selected: s === status }, s)));
  const nameInput = h("input", { id: "name-filter", type: "search", placeholder: "name or id contains…", value: nameFilter });
  const formSlot = h("div");
  const details = h("details", { id: "new-job", class: "panel" }, h("summary", {}, "New job"), formSlot);
  details.addEventListener("toggle", async () => {
    if (details.open && !formSlot.firstChild) formSlot.append(await submitForm((job) => upsert(job, true)));
  });
  statusSelect.addEventListener("change", () => {
    status = statusSelect.value;
    load(false);
  });
  nameInput.addEventListener("input", () => {
    nameFilter = nameInput.value.trim().toLowerCase();
    draw();
  });
  const compare = h("button", { type: "button", onclick: () => {
    if (selected.size < 1) return notice("tick the jobs to compare first");
    location.hash = `#/compare?jobs=${[...selected].join(",")}`;
  } }, "compare ticked");

  main.append(
    h("div", { class: "toolbar" }, h("h1", {}, "Jobs"), statusSelect, nameInput, compare),
    details,
    h("table", { class: "jobs", id: "jobs" },
      h("thead", {}, h("tr", {}, ["", "job", "status", "progress", "global HV", "target only: target", "obstacle only: collision", "evade only: captured", "held-out return HV", "NEU", "created", ""].map((t) => h("th", { title: HEADER_TITLES[t] }, t)))),
      body),
    more,
  );

  const matches = (job) => (!status || job.status === status) && (!nameFilter || `${job.name || ""} ${job.id}`.toLowerCase().includes(nameFilter));
  const order = (a, b) => (a.created_at < b.created_at ? 1 : a.created_at > b.created_at ? -1 : a.id < b.id ? 1 : -1);

  function draw() {
    const shown = [...jobs.values()].filter(matches).sort(order);
    body.replaceChildren(...shown.map((job) => row(job, selected, changed)));
    if (!shown.length) body.append(h("tr", {}, h("td", { colspan: 12, class: "empty" }, loaded ? "No job here yet: submit one with New job." : "Loading…")));
  }

  // one redraw a frame, however many events came (a sweep adds its cells at once)
  let drawing = false;
  function redraw() {
    if (drawing) return;
    drawing = true;
    requestAnimationFrame(() => {
      drawing = false;
      draw();
    });
  }

  function upsert(job, force = false) {
    const known = jobs.get(job.id);
    if (known && known.updated_at > job.updated_at && !force) return;
    if (status && job.status !== status && !known) return;
    jobs.set(job.id, job);
    const existing = body.querySelector(`tr[data-job-id="${job.id}"]`);
    if (existing && matches(job) && !drawing) existing.replaceWith(row(job, selected, changed));
    else redraw();
  }

  async function load(next) {
    const params = new URLSearchParams({ limit: "100" });
    if (status) params.set("status", status);
    if (next && cursor) params.set("cursor", cursor);
    pending = [];
    try {
      const page = await get(`jobs?${params}`);
      if (!next) jobs.clear();
      for (const job of page.items) jobs.set(job.id, job);
      cursor = page.next_cursor;
      more.hidden = !cursor;
      loaded = true;
      for (const event of pending) apply(event);
      draw();
    } catch (error) {
      if (!(error instanceof ApiError && error.status === 401)) notice(`jobs: ${error.message}`, "error");
    } finally {
      pending = null;
    }
  }

  // after a button's request: its answer (the job), or null when the job was deleted
  function changed(answer) {
    if (answer?.deleted) {
      jobs.delete(answer.deleted);
      draw();
    } else if (answer?.id) upsert(answer, true);
  }

  function apply(event) {
    if (event.type === "deleted") {
      jobs.delete(event.job_id);
      redraw();
    } else upsert(event.job);
  }

  const off = bus.on((kind, event) => {
    if (kind === "ready") load(false);
    else if (kind === "job") {
      if (pending) pending.push(event);
      else apply(event);
    }
  });
  draw();
  if (bus.ready) load(false);
  return off;
}
