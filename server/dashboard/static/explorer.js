// The policy explorer: a preference (theta, phi) on sliders and a start state dragged on
// the arena; each change asks the service for the greedy rollout from that state
// (POST /v1/policies/{id}/rollout), the steering and fired rules there (POST .../act) and
// the global Q per ray there (GET .../front), and draws them. A change cancels the
// requests of the one before it, so only the latest is drawn.

import { ApiError, get, post } from "./api.js";
import { bus } from "./bus.js";
import { h, notice, number, s } from "./util.js";

const HALF_PI = Math.PI / 2;
const INPUTS = {
  paper: ["d_ET", "d_EP", "d_EO", "b_E"],
  bearings: ["d_ET", "d_EP", "d_EO", "beta_T", "beta_P"],
  bearings_obstacle: ["d_ET", "d_EP", "d_EO", "beta_T", "beta_P", "beta_O"],
};
const AXES = { "evade only": [HALF_PI, 0], "target only": [HALF_PI, HALF_PI], "obstacle only": [0, 0] };
const PBI_PENALTY = 5;
const SETS = { distance: "distance_sets", heading: "angle_sets", bearing: "bearing_sets" };

// The rules of the policy's grid: the product of each input's set count, as
// TrainConfig.rule_count (an input's kind as mofql.fuzzy.input_kind); null for inputs not
// known here.
export function ruleCount(config) {
  const kind = (name) => (name.startsWith("d_") ? "distance" : name === "b_E" ? "heading" : "bearing");
  return INPUTS[config.inputs]?.reduce((n, name) => n * config[SETS[kind(name)]], 1) ?? null;
}

export function direction(theta, phi) {
  return [Math.sin(theta) * Math.cos(phi), Math.sin(theta) * Math.sin(phi), Math.cos(theta)];
}

// The index of the point of `points` that the preference picks under `measure`, as
// mofql.pareto.preferred_point does (ties to the lower index).
export function preferredPoint(points, reference, theta, phi, measure) {
  const d = direction(theta, phi);
  const total = d[0] + d[1] + d[2];
  const w = d.map((v) => v / total);
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  let best = 0;
  if (measure === "ray") {
    let bestDistance = Infinity;
    let bestProjection = -Infinity;
    points.forEach((q, j) => {
      const v = q.map((x, i) => x - reference[i]);
      const p = dot(v, d);
      const across = v.map((x, i) => x - p * d[i]);
      const distance = dot(across, across);
      if (distance < bestDistance || (distance === bestDistance && p > bestProjection)) [best, bestDistance, bestProjection] = [j, distance, p];
    });
    return best;
  }
  if (measure === "linear") {
    let bestScore = -Infinity;
    points.forEach((q, j) => {
      const score = dot(w, q);
      if (score > bestScore) [best, bestScore] = [j, score];
    });
    return best;
  }
  const ideal = [0, 1, 2].map((i) => Math.max(...points.map((q) => q[i])));
  const nadir = [0, 1, 2].map((i) => Math.min(...points.map((q) => q[i])));
  if (measure === "chebyshev") {
    let bestGap = Infinity;
    let bestScore = -Infinity;
    points.forEach((q, j) => {
      const gap = Math.max(...[0, 1, 2].map((i) => w[i] * (ideal[i] - q[i])));
      const score = dot(w, q);
      if (gap < bestGap || (gap === bestGap && score > bestScore)) [best, bestGap, bestScore] = [j, gap, score];
    });
    return best;
  }
  let bestScore = -Infinity; // "box"
  points.forEach((q, j) => {
    const u = q.map((x, i) => (ideal[i] - nadir[i] > 0 ? (x - nadir[i]) / (ideal[i] - nadir[i]) : 0));
    const along = dot(u, d);
    const e = u.map((x, i) => x - along * d[i]);
    const score = along - PBI_PENALTY * Math.sqrt(dot(e, e));
    if (score > bestScore) [best, bestScore] = [j, score];
  });
  return best;
}

function slider(id, text, min, max, value, step) {
  const input = h("input", { id, type: "range", min, max, step, value });
  const shown = h("output", { for: id });
  const update = () => {
    const v = Math.min(Number(max), Number(input.value));
    shown.textContent = `${v.toFixed(3)} rad (${((v * 180) / Math.PI).toFixed(1)}°)`;
  };
  input.addEventListener("input", update);
  update();
  // set by the page (a preset, the stored start): the label too, no input event
  const set = (value) => {
    input.value = value;
    update();
  };
  return { input, set, element: h("div", { class: "slider" }, h("label", { for: id }, text), input, shown) };
}

export function explorerPage(main, { id }) {
  let job = null;
  let state = null; // {evader: {x, y, heading}, pursuer: {x, y}}
  let controller = null;
  let sequence = 0;

  const theta = slider("theta", "θ (0: obstacle only)", 0, HALF_PI, Math.PI / 4, "any");
  const phi = slider("phi", "φ (0: evade, π/2: target)", 0, HALF_PI, Math.PI / 4, "any");
  const heading = slider("heading", "evader heading", -Math.PI, Math.PI, 0, "any");
  // a range input's value is a decimal string: its end may round past pi/2
  const angle = (input) => Math.min(Number(input.max), Math.max(Number(input.min), Number(input.value)));
  const weights = h("p", { class: "hint", id: "weights" });
  const outcome = h("div", { id: "outcome", class: "figures" });
  const rules = h("div", { id: "rules" });
  const front = h("div", { id: "front", class: "chart front" });
  const timing = h("small", { id: "timing", class: "hint" });
  const svg = s("svg", { id: "arena", class: "arena", role: "img", "aria-label": "the arena" });
  const world = s("g");
  const axes = s("g", { id: "arena-axes", class: "axes" });
  svg.append(world, axes);

  const presets = h("div", { class: "presets" }, Object.entries(AXES).map(([name, [t, p]]) =>
    h("button", { type: "button", class: "small", onclick: () => {
      theta.set(t);
      phi.set(p);
      change();
    } }, name)));

  main.append(
    h("div", { class: "toolbar" }, h("h1", {}, "Policy explorer"), h("a", { href: `#/jobs/${id}`, id: "job-link" }, id)),
    h("div", { class: "explorer" },
      h("section", { class: "panel" }, h("h2", {}, "Arena"), h("p", { class: "hint" }, "Drag the evader (blue) or the pursuer (red) to set the start; the path is the policy's greedy episode from there."), svg, outcome, timing),
      h("section", { class: "panel" }, h("h2", {}, "Preference"), theta.element, phi.element, presets, weights, heading.element,
        h("h2", {}, "At the start state"), rules)),
    h("section", { class: "panel" }, h("h2", {}, "Global Q per ray at the start state"), h("p", { class: "hint" }, "Each ray's Q*_i(x) (m, discounted sums of distance changes); the diamond is the point the preference picks among them under the policy's preference measure."), front),
  );

  const pt = svg.createSVGPoint();
  function toArena(event) {
    pt.x = event.clientX;
    pt.y = event.clientY;
    const p = pt.matrixTransform(world.getScreenCTM().inverse());
    const c = job.config;
    return [Math.min(c.arena_width, Math.max(0, p.x)), Math.min(c.arena_height, Math.max(0, p.y))];
  }

  // The field with its metre ticks, the target and the obstacle once; the paths and the
  // players on each change.
  const layer = { paths: s("g"), players: s("g") };
  function drawField() {
    const c = job.config;
    const W = c.arena_width;
    const H = c.arena_height;
    const size = 0.035 * Math.max(W, H); // of the tick labels, in metres
    svg.setAttribute("viewBox", `${-3.4 * size} -0.3 ${W + 3.4 * size + 0.3} ${H + 3.6 * size + 0.3}`);
    world.setAttribute("transform", `translate(0 ${H}) scale(1 -1)`);
    drawTicks(W, H, size);
    const grid = [];
    for (let x = 1; x < W; x++) grid.push(s("line", { x1: x, y1: 0, x2: x, y2: H, class: "grid" }));
    for (let y = 1; y < H; y++) grid.push(s("line", { x1: 0, y1: y, x2: W, y2: y, class: "grid" }));
    world.replaceChildren(
      s("clipPath", { id: "arena-clip" }, s("rect", { x: 0, y: 0, width: W, height: H })),
      s("rect", { x: 0, y: 0, width: W, height: H, class: "field" }),
      ...grid,
      s("circle", { cx: c.target_x, cy: c.target_y, r: c.target_radius, class: "target", "clip-path": "url(#arena-clip)" }),
      s("circle", { cx: c.obstacle_x, cy: c.obstacle_y, r: c.obstacle_radius, class: "obstacle" }),
      layer.paths,
      layer.players,
    );
  }

  // Ticks in metres below the field and left of it, at most 6 steps apart, and the axes'
  // names, outside the flipped world so that the text stands upright.
  function drawTicks(W, H, size) {
    const step = [1, 2, 5, 10, 20, 50, 100, 200, 500].find((d) => Math.max(W, H) / d <= 6) ?? 1000;
    const at = (end) => Array.from({ length: Math.floor(end / step + 1e-9) + 1 }, (_, i) => i * step);
    axes.replaceChildren(
      ...at(W).flatMap((x) => [
        s("line", { x1: x, y1: H, x2: x, y2: H + 0.4 * size, class: "tick" }),
        s("text", { x, y: H + 1.5 * size, "font-size": size, "text-anchor": "middle", class: "tick", dataset: { axis: "x" } }, number(x)),
      ]),
      ...at(H).flatMap((y) => [
        s("line", { x1: -0.4 * size, y1: H - y, x2: 0, y2: H - y, class: "tick" }),
        s("text", { x: -0.7 * size, y: H - y + 0.35 * size, "font-size": size, "text-anchor": "end", class: "tick", dataset: { axis: "y" } }, number(y)),
      ]),
      s("text", { x: W / 2, y: H + 3 * size, "font-size": size, "text-anchor": "middle", class: "axis-title" }, "x (m)"),
      s("text", { transform: `translate(${-2.4 * size} ${H / 2}) rotate(-90)`, "font-size": size, "text-anchor": "middle", class: "axis-title" }, "y (m)"),
    );
  }

  function drawPlayers() {
    const e = state.evader;
    const p = state.pursuer;
    const evader = s("g", { id: "evader", class: "player evader", tabindex: 0 },
      s("circle", { cx: e.x, cy: e.y, r: 0.28 }),
      s("line", { x1: e.x, y1: e.y, x2: e.x + 0.6 * Math.cos(e.heading), y2: e.y + 0.6 * Math.sin(e.heading) }));
    const pursuer = s("g", { id: "pursuer", class: "player pursuer", tabindex: 0 }, s("circle", { cx: p.x, cy: p.y, r: 0.28 }));
    layer.players.replaceChildren(pursuer, evader);
    drag(evader, (x, y) => Object.assign(state.evader, { x, y }));
    drag(pursuer, (x, y) => Object.assign(state.pursuer, { x, y }));
  }

  function drawPaths(rollout) {
    const evaderPoints = rollout.trajectory.map((t) => [t.evader.x, t.evader.y]);
    const pursuerPoints = rollout.trajectory.map((t) => [t.pursuer.x, t.pursuer.y]);
    const line = (points) => points.map(([x, y]) => `${x},${y}`).join(" ");
    const end = evaderPoints.at(-1);
    layer.paths.replaceChildren(
      s("polyline", { id: "pursuer-path", class: "path pursuer", points: line(pursuerPoints), dataset: { points: JSON.stringify(pursuerPoints) } }),
      s("polyline", { id: "evader-path", class: "path evader", points: line(evaderPoints), dataset: { points: JSON.stringify(evaderPoints) } }),
      ...(end ? [s("circle", { cx: end[0], cy: end[1], r: 0.12, class: "end" })] : []),
    );
  }

  function drag(element, move) {
    element.addEventListener("pointerdown", (event) => {
      event.preventDefault();
      svg.setPointerCapture(event.pointerId);
      const onMove = (e) => {
        const [x, y] = toArena(e);
        move(x, y);
        change();
      };
      const onUp = () => {
        svg.removeEventListener("pointermove", onMove);
        svg.removeEventListener("pointerup", onUp);
      };
      svg.addEventListener("pointermove", onMove);
      svg.addEventListener("pointerup", onUp);
    });
  }

  function drawRules(action) {
    const names = INPUTS[job.config.inputs] || action.observation.map((_, i) => `x${i}`);
    rules.dataset.seq = String(sequence);
    const total = ruleCount(job.config);
    const fired = `${number(action.rules.length)}${total === null ? "" : ` of ${number(total)}`} rules`;
    rules.replaceChildren(
      h("p", {}, "Steering ", h("strong", { id: "steering" }, `${action.steering.toFixed(4)} rad (${((action.steering * 180) / Math.PI).toFixed(1)}°)`), " = Σ strength × action steering over the fired rules."),
      h("p", { class: "hint" }, "Inputs: ", names.map((n, i) => `${n} = ${number(action.observation[i], 3)}`).join(", ")),
      h("p", { id: "rules-count" }, h("strong", {}, fired), " fire at this state, each with its normalised firing strength and the action it picks for the preference; the others have strength 0 here and play no part."),
      h("div", { class: "scroll" }, h("table", { class: "rules" }, h("thead", {}, h("tr", {}, ["rule", "strength", "action", "action steering"].map((t) => h("th", {}, t)))),
        h("tbody", {}, action.rules.map((r) => h("tr", {}, h("td", { class: "num" }, r.rule), h("td", { class: "num" }, r.strength.toFixed(3)), h("td", { class: "num" }, r.action), h("td", { class: "num" }, `${((r.action_steering * 180) / Math.PI).toFixed(1)}°`)))))),
    );
  }

  function drawFront(answer, t, p) {
    const qs = answer.rays.map((r) => r.q);
    const chosen = preferredPoint(qs, answer.reference, t, p, job.config.preference_measure || "ray");
    const pick = (keep) => answer.rays.filter((r) => keep(r));
    const trace = (rays, name, marker) => ({
      type: "scatter3d", mode: "markers", name, marker,
      x: rays.map((r) => r.q[0]), y: rays.map((r) => r.q[1]), z: rays.map((r) => r.q[2]),
      text: rays.map((r) => `ray ${r.ray}: θ ${r.theta.toFixed(3)}, φ ${r.phi.toFixed(3)}`), hoverinfo: "text+x+y+z",
    });
    const c = answer.rays[chosen];
    front.dataset.chosen = String(c.ray);
    Plotly.react(front, [
      trace(pick((r) => r.non_dominated && r.ray !== c.ray), "non-dominated", { size: 4, color: "#1f77b4" }),
      trace(pick((r) => !r.non_dominated && r.ray !== c.ray), "dominated", { size: 3, color: "#bbbbbb" }),
      trace([c], `picked by θ ${t.toFixed(2)}, φ ${p.toFixed(2)} (${job.config.preference_measure})`, { size: 8, color: "#d62728", symbol: "diamond" }),
    ], {
      // the camera back from plotly's default (1.25, 1.25, 1.25) and lower, so that the
      // cube's axis titles stay inside the scene, which clips them at its edges
      height: 500, margin: { t: 10, r: 0, b: 0, l: 0 }, legend: { orientation: "h", y: 0 }, uirevision: "keep",
      scene: {
        camera: { eye: { x: 1.6, y: 1.6, z: 0.9 } },
        xaxis: { title: { text: "Q evade (EP)" } }, yaxis: { title: { text: "Q target (ET)" } }, zaxis: { title: { text: "Q obstacle (EO)" } },
      },
    }, { displaylogo: false, responsive: true });
  }

  // The rollout's path first (what the latency is measured on), then, in a later task, the
  // rules and the 3-D front of the same change, unless a newer change came meanwhile.
  function change() {
    const started = performance.now();
    const t = angle(theta.input);
    const p = angle(phi.input);
    state.evader.heading = angle(heading.input);
    const d = direction(t, p);
    const total = d[0] + d[1] + d[2];
    weights.textContent = `weights: evade ${(d[0] / total).toFixed(2)}, target ${(d[1] / total).toFixed(2)}, obstacle ${(d[2] / total).toFixed(2)}`;
    drawPlayers();
    controller?.abort();
    controller = new AbortController();
    const signal = controller.signal;
    const mine = ++sequence;
    const start = { evader: { ...state.evader }, pursuer: { x: state.pursuer.x, y: state.pursuer.y } };
    const query = new URLSearchParams({ evader_x: start.evader.x, evader_y: start.evader.y, evader_heading: start.evader.heading, pursuer_x: start.pursuer.x, pursuer_y: start.pursuer.y });
    const failed = (error) => {
      if (error.name === "AbortError" || mine !== sequence) return;
      notice(error instanceof ApiError ? error.message : String(error), "error");
    };
    let pathDrawn = false;
    let rest = 2; // the rules and the front, drawn after the path
    const later = [];
    const afterPath = (draw) => {
      const work = () => {
        if (mine !== sequence) return;
        draw();
        if (--rest === 0) {
          requestAnimationFrame(() => {
            if (mine === sequence) svg.dataset.complete = (performance.now() - started).toFixed(1);
          });
        }
      };
      if (pathDrawn) setTimeout(work, 0);
      else later.push(work);
    };
    post(`policies/${id}/rollout`, { state: start, theta: t, phi: p }, { signal }).then((rollout) => {
      if (mine !== sequence) return;
      drawPaths(rollout);
      const path = svg.querySelector("#evader-path");
      Object.assign(path.dataset, { theta: String(t), phi: String(p), seq: String(mine), state: JSON.stringify(start) });
      outcome.replaceChildren(
        h("div", { class: "figure" }, h("strong", { id: "rollout-outcome" }, rollout.outcome), h("span", {}, "outcome")),
        h("div", { class: "figure" }, h("strong", { id: "rollout-steps" }, rollout.steps), h("span", {}, "steps")),
        h("div", { class: "figure" }, h("strong", {}, rollout.return.map((v) => v.toFixed(2)).join(", ")), h("span", {}, "return (EP, ET, EO), m")),
        h("div", { class: "figure" }, h("strong", {}, `${rollout.min_obstacle_distance.toFixed(2)} m`), h("span", {}, "closest to the obstacle")),
      );
      requestAnimationFrame(() => {
        if (mine !== sequence) return;
        const ms = performance.now() - started;
        svg.dataset.latency = ms.toFixed(1);
        svg.dataset.drawn = String(mine);
        timing.textContent = `path drawn ${ms.toFixed(0)} ms after the change`;
        pathDrawn = true;
        for (const work of later.splice(0)) setTimeout(work, 0);
      });
    }, failed);
    post(`policies/${id}/act`, { state: start, theta: t, phi: p }, { signal }).then((action) => afterPath(() => drawRules(action)), failed);
    get(`policies/${id}/front?${query}`, { signal }).then((answer) => afterPath(() => drawFront(answer, t, p)), failed);
  }

  for (const control of [theta, phi, heading]) control.input.addEventListener("input", change);

  async function load() {
    try {
      job = await get(`jobs/${id}`);
      if (job.status !== "succeeded") {
        main.replaceChildren(h("p", { class: "empty" }, `Job ${id} is ${job.status}: only a succeeded job has a policy to explore.`));
        return;
      }
      const stored = await get(`policies/${id}/front`); // at the policy's default start
      const e = stored.state.evader;
      const p = stored.state.pursuer;
      state = { evader: { x: e.x, y: e.y, heading: e.heading }, pursuer: { x: p.x, y: p.y } };
      drawField();
      heading.set(e.heading);
      change();
    } catch (error) {
      if (error instanceof ApiError && error.status === 404) main.replaceChildren(h("p", { class: "error" }, `No job ${id}.`));
      else if (!(error instanceof ApiError && error.status === 401)) notice(error.message, "error");
    }
  }

  if (bus.ready) load();
  const off = bus.on((kind) => kind === "ready" && !job && load());
  return () => {
    off();
    controller?.abort();
    if (window.Plotly) Plotly.purge(front);
  };
}
