// The dashboard's only way to the service: every data call goes to /v1 with the bearer
// token of this tab (sessionStorage), so the page sees what the API lets it see, no more.

const TOKEN_KEY = "mofql.token";

export const auth = {
  get token() {
    return sessionStorage.getItem(TOKEN_KEY);
  },
  set(token) {
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
  },
};

// An answer that is not 2xx: `problem` is the RFC 9457 document the API sent.
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

let unauthorized = () => {};
export function onUnauthorized(handler) {
  unauthorized = handler;
}

function headers(extra = {}) {
  const all = { ...extra };
  if (auth.token) all.Authorization = `Bearer ${auth.token}`;
  return all;
}

export async function request(method, path, { body, signal, raw } = {}) {
  const init = { method, signal, headers: headers(body === undefined ? {} : { "Content-Type": "application/json" }) };
  if (body !== undefined) init.body = JSON.stringify(body);
  const answer = await fetch(`v1/${path}`, init);
  if (!answer.ok) {
    let problem;
    try {
      problem = await answer.json();
    } catch {
      problem = { status: answer.status, title: answer.statusText, detail: answer.statusText };
    }
    if (answer.status === 401) unauthorized(problem);
    throw new ApiError(answer.status, problem);
  }
  if (raw) return answer;
  return answer.status === 204 ? null : answer.json();
}

export const get = (path, options) => request("GET", path, options);
export const post = (path, body, options) => request("POST", path, { ...options, body });
export const del = (path) => request("DELETE", path);

// A binary answer (a policy file, a figure) as an object URL, with its file name.
export async function blob(path) {
  const answer = await request("GET", path, { raw: true });
  const disposition = answer.headers.get("content-disposition") || "";
  const name = /filename="([^"]+)"/.exec(disposition);
  return { url: URL.createObjectURL(await answer.blob()), name: name ? name[1] : path.split("/").pop() };
}

export async function download(path) {
  const file = await blob(path);
  const link = document.createElement("a");
  link.href = file.url;
  link.download = file.name;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(file.url), 10_000);
  return file.name;
}

// GET /v1/events read with fetch(), so that it carries the Authorization header (an
// EventSource cannot). `handlers.ready()` runs when the stream is (re)opened and the
// service has seen the jobs as they are: load what is shown then; `handlers.job(event)`
// for each change. It reconnects after a drop; `close()` ends it.
export function subscribe(handlers) {
  let controller = null;
  let closed = false;
  let retry = 500;
  const state = { live: false };

  async function run() {
    while (!closed) {
      controller = new AbortController();
      try {
        const answer = await fetch("v1/events", { headers: headers({ Accept: "text/event-stream" }), signal: controller.signal });
        if (answer.status === 401) {
          unauthorized(await answer.json());
          return;
        }
        if (!answer.ok) throw new Error(`events: HTTP ${answer.status}`);
        const reader = answer.body.pipeThrough(new TextDecoderStream()).getReader();
        let buffer = "";
        for (;;) {
          const { value, done } = await reader.read();
          if (done) break;
          buffer += value;
          let end;
          while ((end = buffer.indexOf("\n\n")) >= 0) {
            const message = buffer.slice(0, end);
            buffer = buffer.slice(end + 2);
            dispatch(message);
          }
        }
      } catch (error) {
        if (closed || error.name === "AbortError") return;
      }
      setLive(false);
      if (closed) return;
      await new Promise((resolve) => setTimeout(resolve, retry));
      retry = Math.min(retry * 2, 8000);
    }
  }

  function dispatch(message) {
    let event = "message";
    const data = [];
    for (const line of message.split("\n")) {
      if (line.startsWith(":")) continue; // a keepalive
      const colon = line.indexOf(":");
      const field = colon < 0 ? line : line.slice(0, colon);
      const value = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
      if (field === "event") event = value;
      else if (field === "data") data.push(value);
    }
    if (!data.length) return;
    const payload = JSON.parse(data.join("\n"));
    if (event === "ready") {
      retry = 500;
      setLive(true);
      handlers.ready?.();
    } else if (event === "job") handlers.job?.(payload);
    else if (event === "unauthorized") {
      closed = true;
      unauthorized(payload);
    }
  }

  function setLive(live) {
    state.live = live;
    handlers.live?.(live);
  }

  run();
  return {
    state,
    close() {
      closed = true;
      controller?.abort();
    },
  };
}
