// Small DOM and formatting helpers.

function fill(element, attributes, children) {
  for (const [key, value] of Object.entries(attributes || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key.startsWith("on") && typeof value === "function") element.addEventListener(key.slice(2), value);
    else if (key === "dataset") Object.assign(element.dataset, value);
    else if (key === "text") element.textContent = value;
    else element.setAttribute(key, value === true ? "" : value);
  }
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    element.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return element;
}

export const h = (tag, attributes, ...children) => fill(document.createElement(tag), attributes, children);
export const s = (tag, attributes, ...children) =>
  fill(document.createElementNS("http://www.w3.org/2000/svg", tag), attributes, children);

export function number(value, digits = 3) {
  if (value === null || value === undefined || Number.isNaN(value)) return "–";
  if (Number.isInteger(value) && Math.abs(value) < 1e6) return String(value);
  return Number(value).toPrecision(digits);
}

export const fixed = (value, digits) => (value === null || value === undefined ? "–" : Number(value).toFixed(digits));

export const rate = (value) => (value === null || value === undefined ? "–" : `${(100 * value).toFixed(1)}%`);

export function when(iso) {
  if (!iso) return "–";
  const moment = new Date(iso);
  return moment.toLocaleString(undefined, { month: "short", day: "numeric", hour: "2-digit", minute: "2-digit", second: "2-digit" });
}

export function seconds(value) {
  if (value === null || value === undefined) return "–";
  if (value < 120) return `${value.toFixed(1)} s`;
  if (value < 7200) return `${(value / 60).toFixed(1)} min`;
  return `${(value / 3600).toFixed(1)} h`;
}

export const badge = (status) => h("span", { class: `badge ${status}`, dataset: { status } }, status);

export function progressBar(progress) {
  const share = progress.total ? progress.episode / progress.total : 0;
  return h(
    "div",
    { class: "progress", title: `${progress.episode} of ${progress.total} episodes`, dataset: { episode: progress.episode, total: progress.total } },
    h("div", { class: "bar", style: `width: ${(100 * share).toFixed(1)}%` }),
    h("span", {}, `${progress.episode} / ${progress.total}`),
  );
}

export const label = (job) => (job.name ? `${job.id} (${job.name})` : job.id);

// Run `work` at most every `interval` ms, the last call always run.
export function throttle(work, interval) {
  let last = 0;
  let timer = null;
  return (...args) => {
    const wait = last + interval - Date.now();
    clearTimeout(timer);
    if (wait <= 0) {
      last = Date.now();
      work(...args);
    } else {
      timer = setTimeout(() => {
        last = Date.now();
        work(...args);
      }, wait);
    }
  };
}

// A message for the user, at the top of the page, for a few seconds.
export function notice(text, kind = "info") {
  const area = document.getElementById("notice");
  const item = h("div", { class: `note ${kind}`, role: kind === "error" ? "alert" : "status" }, text);
  area.append(item);
  setTimeout(() => item.remove(), kind === "error" ? 8000 : 4000);
}
