// The dashboard's shell: the token prompt, the one event stream, the pages by URL hash.

import { ApiError, auth, get, onUnauthorized, subscribe } from "./api.js";
import { bus, emit } from "./bus.js";
import { comparePage } from "./compare.js";
import { explorerPage } from "./explorer.js";
import { jobPage } from "./job.js";
import { jobsPage } from "./jobs.js";
import { sweepPage, sweepsPage } from "./sweeps.js";
import { h } from "./util.js";

const ROUTES = [
  [/^#?\/?(jobs)?(\?.*)?$/, jobsPage, "jobs"],
  [/^#\/jobs\/([\w-]+)$/, jobPage, "jobs"],
  [/^#\/explore\/([\w-]+)$/, explorerPage, "jobs"],
  [/^#\/sweeps$/, sweepsPage, "sweeps"],
  [/^#\/sweeps\/([\w-]+)$/, sweepPage, "sweeps"],
  [/^#\/compare(\?.*)?$/, comparePage, "compare"],
];

let stream = null;
let cleanup = null;
const main = document.getElementById("main");

function showPage() {
  const hash = location.hash || "#/";
  if (cleanup) cleanup();
  cleanup = null;
  main.replaceChildren();
  for (const [pattern, page, tab] of ROUTES) {
    const match = pattern.exec(hash);
    if (!match) continue;
    for (const link of document.querySelectorAll("nav a[data-tab]")) link.classList.toggle("active", link.dataset.tab === tab);
    const query = new URLSearchParams((hash.split("?")[1]) || "");
    cleanup = page(main, { id: match[1], query }) || null;
    return;
  }
  main.append(h("p", { class: "empty" }, "No such page. ", h("a", { href: "#/" }, "The jobs.")));
}

// `problem`: the 401 that asked; its reason is shown when a token had been given (a first
// visit needs none)
function askForToken(problem) {
  const hadToken = Boolean(auth.token);
  stream?.close();
  stream = null;
  if (cleanup) cleanup();
  cleanup = null;
  auth.set(null);
  document.body.classList.add("locked");
  setLive(false);
  const input = h("input", { type: "password", id: "token", name: "token", autocomplete: "off", placeholder: "mofql_...", required: true, size: 52 });
  const why = hadToken || problem?.signedOut ? problem?.detail : null;
  const form = h(
    "form",
    { class: "token-form", id: "token-form" },
    h("h2", {}, "This service needs a token"),
    h("p", {}, "Authentication is on: paste a bearer token (", h("code", {}, "mofql token create"), "). It is kept in this tab only (sessionStorage) and sent as ", h("code", {}, "Authorization: Bearer"), " with every request."),
    why ? h("p", { class: "error", role: "alert" }, why) : null,
    h("label", {}, "Token ", input),
    h("button", { type: "submit" }, "Use this token"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    auth.set(input.value.trim());
    await start();
  });
  main.replaceChildren(form);
  input.focus();
}

function setLive(live) {
  const dot = document.getElementById("live");
  dot.classList.toggle("on", live);
  dot.title = live ? "live: job events are streaming" : "not connected to the job events";
  dot.dataset.live = String(live);
}

async function start() {
  try {
    const version = await get("version");
    document.getElementById("version").textContent = `mofql ${version.version} · API ${version.api}`;
  } catch (error) {
    if (error instanceof ApiError && error.status === 401) return; // askForToken has run
    main.replaceChildren(h("p", { class: "error" }, `The service does not answer: ${error.message}`));
    return;
  }
  document.body.classList.remove("locked");
  document.getElementById("logout").hidden = !auth.token;
  stream = subscribe({
    ready: () => {
      bus.ready = true;
      emit("ready");
    },
    job: (event) => emit("job", event),
    live: setLive,
  });
  showPage();
}

onUnauthorized((problem) => askForToken(problem));
window.addEventListener("hashchange", () => {
  if (!document.body.classList.contains("locked")) showPage();
});
document.getElementById("logout").addEventListener("click", () => askForToken({ detail: "The token was forgotten in this tab.", signedOut: true }));
start();
