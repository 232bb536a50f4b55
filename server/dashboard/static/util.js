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

const formats = new Map();
function format(options) {
  const key = JSON.stringify(options);
  if (!formats.has(key)) formats.set(key, new Intl.NumberFormat("en-US", options));
  return formats.get(key);
}

// A number as every page writes one: thousands separated, never in scientific notation
// (9,737 beside 10,814, not 1.081e+4); `digits` significant digits, but no digit before
// the point dropped.
export function number(value, digits = 3) {
  if (value === null || value === undefined || Number.isNaN(value)) return "–";
  if (Number.isInteger(value) || Math.abs(value) >= 10 ** digits) return format({ maximumFractionDigits: 0 }).format(value);
  return format({ minimumSignificantDigits: digits, maximumSignificantDigits: digits }).format(value);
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
    { class: "progress", title: `${number(progress.episode)} of ${number(progress.total)} episodes`, dataset: { episode: progress.episode, total: progress.total } },
    h("div", { class: "bar", style: `width: ${(100 * share).toFixed(1)}%` }),
    h("span", {}, `${number(progress.episode)} / ${number(progress.total)}`),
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
