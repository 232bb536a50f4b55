"""The web dashboard in a real browser: Debian's chromium driven by Playwright, against a
real `mofql serve` with real workers. Every test fails on a request to any host but the
service's and on a console error it did not expect (the 4xx answers a test provokes).

Each page's screenshot is written to MOFQL_UI_SCREENSHOTS (a directory; `docs/ui` to
refresh the committed ones) or, without it, to the test's temporary directory."""

from __future__ import annotations

import io
import json
import math
import os
import re
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

from mofql.config import TrainConfig
from tests.service import TINY, Service, submit, wait_for

sync_api = pytest.importorskip("playwright.sync_api", reason="playwright (the dev extra)")
Image = pytest.importorskip("PIL.Image", reason="pillow (matplotlib's, the dev extra)")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
H10 = {"episodes": 60, "n_rays": 10, "eval_starts": 2, "max_steps": 150, "seed": 4}
LONG = {**TINY, "episodes": 100000}  # runs until it is cancelled
TEXTS = "(elements) => elements.map((e) => e.textContent)"
ALL_CELLS = (
    "(s) => [...document.querySelectorAll('#cells tbody tr')].every(r => r.dataset.status === s)"
)


@pytest.fixture(scope="module")
def service(tmp_path_factory) -> Iterator[Service]:
    running = Service(tmp_path_factory.mktemp("dashboard"), workers=2)
    try:
        running.start()
        yield running
    finally:  # also when it never got ready: no process is left behind
        running.stop()


@pytest.fixture(scope="module")
def client(service) -> Iterator[httpx.Client]:
    with service.client() as c:
        yield c


@pytest.fixture(scope="module")
def trained(client) -> dict:
    """A succeeded job of H = 10, the explorer's policy (submitted first, trained meanwhile)."""
    return submit(client, H10, name="h10")


@pytest.fixture(scope="module")
def browser() -> Iterator:
    if CHROMIUM is None:
        pytest.skip("no chromium: `apt-get install chromium` (.ci/run installs it)")
    with sync_api.sync_playwright() as playwright:
        launched = playwright.chromium.launch(
            executable_path=CHROMIUM, args=["--no-sandbox", "--enable-unsafe-swiftshader"]
        )
        yield launched
        launched.close()


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    directory = os.environ.get("MOFQL_UI_SCREENSHOTS")
    path = Path(directory) if directory else tmp_path_factory.mktemp("screenshots")
    path.mkdir(parents=True, exist_ok=True)
    return path


class Tab:
    """A browser tab of its own (its own sessionStorage) that records every request, the
    ones to another host (aborted), the console's errors and the page's exceptions."""

    def __init__(self, browser, service: Service) -> None:
        self.service = service
        self.netloc = urlsplit(service.url).netloc
        self.context = browser.new_context(viewport={"width": 1360, "height": 900})
        self.foreign: list[str] = []
        self.errors: list[str] = []
        self.requests: list[tuple[str, str]] = []
        self.context.route("**/*", self._route)
        self.page = self.context.new_page()
        self.page.set_default_timeout(60_000)
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda error: self.errors.append(f"exception: {error}"))
        self.page.on("dialog", lambda dialog: dialog.accept())

    def _route(self, route) -> None:
        url = route.request.url
        self.requests.append((route.request.method, url))
        # data: and the page's own blob: URLs (a downloaded figure) stay in the browser
        if url.startswith("data:") or urlsplit(url.removeprefix("blob:")).netloc == self.netloc:
            route.continue_()
        else:
            self.foreign.append(url)
            route.abort()

    def open(self, fragment: str = "") -> None:
        self.page.goto(f"{self.service.url}/{fragment}")

    def live(self) -> None:
        """Wait until the page's event stream is open."""
        self.page.wait_for_selector("#live[data-live='true']", state="attached")

    def check(self, *statuses: int) -> None:
        """No request left the service; no console error but the answers of `statuses`."""
        assert self.foreign == [], self.foreign
        expected = tuple(f"status of {s} " for s in statuses)
        unexpected = [
            e
            for e in self.errors
            if not (e.startswith("Failed to load resource") and any(s in e for s in expected))
        ]
        assert unexpected == [], unexpected

    def shot(self, directory: Path, name: str) -> None:
        self.page.wait_for_timeout(300)  # let a transition finish
        self.page.screenshot(path=str(directory / f"{name}.png"), full_page=True)

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def tab(browser, service) -> Iterator[Tab]:
    opened = Tab(browser, service)
    yield opened
    opened.close()


def _row(tab: Tab, job_id: str):
    return tab.page.locator(f"#jobs tr[data-job-id='{job_id}']")


BIG_SEED = 2**53 + 1  # the first integer a JavaScript number cannot hold


def test_a_job_submitted_through_the_form_appears_and_runs_to_success_live(tab, trained):
    tab.open()
    tab.live()
    tab.page.evaluate("window.sameDocument = true")
    tab.page.click("#new-job summary")
    tab.page.fill("#field-name", "from the form")
    tab.page.fill("#field-episodes", "800")
    tab.page.fill("#field-n_rays", "3")
    tab.page.fill("#field-seed", str(BIG_SEED))
    tab.page.click("#submit-form details summary")
    tab.page.fill("#field-eval_starts", "2")
    tab.page.fill("#field-max_steps", "150")
    tab.page.click("#submit-form button[type=submit]")
    row = tab.page.locator("#jobs tr", has_text="from the form")
    row.wait_for()
    job_id = row.get_attribute("data-job-id")
    seen: set[int] = set()
    deadline = time.monotonic() + 120
    while row.get_attribute("data-status") != "succeeded":
        assert time.monotonic() < deadline, f"still {row.get_attribute('data-status')}"
        seen.add(int(row.locator(".progress").get_attribute("data-episode")))
        time.sleep(0.1)
    moving = sorted(e for e in seen if 0 < e < 800)
    assert len(moving) >= 2, f"the progress bar showed only {sorted(seen)}"
    assert row.locator(".progress").get_attribute("data-episode") == "800"
    # the quality figures of the evaluation, as the API has them
    quality = tab.service.client().get(f"/v1/jobs/{job_id}").json()["quality"]
    target = f"{100 * quality['target_only_target_rate']:.1f}%"
    assert row.locator("td[data-quality='target']").inner_text() == target
    neu = f"{quality['normalised_expected_utility']:.3f}"
    assert row.locator("td[data-quality='neu']").inner_text() == neu
    # all of it without a reload, and from the event stream: the list was read once, and
    # no job was polled
    assert tab.page.evaluate("window.sameDocument") is True
    reads = [url for method, url in tab.requests if method == "GET" and "/v1/jobs" in url]
    assert len(reads) == 1 and "/v1/jobs?" in reads[0], reads
    body = tab.service.client().get(f"/v1/jobs/{job_id}").json()
    assert body["name"] == "from the form"
    assert {k: body["config"][k] for k in ("episodes", "n_rays", "eval_starts", "max_steps")} == {
        "episodes": 800,
        "n_rays": 3,
        "eval_starts": 2,
        "max_steps": 150,
    }
    assert body["config"]["seed"] == BIG_SEED  # exactly, though past a JavaScript number's
    tab.check()


def test_a_validation_error_shows_at_its_field(tab, shots):
    tab.open()
    tab.live()
    tab.page.click("#new-job summary")
    tab.page.fill("#field-name", "invalid")
    tab.page.fill("#field-tau", "-1")
    tab.page.click("#submit-form details summary")
    tab.page.fill("#field-gamma", "1.5")
    tab.page.click("#submit-form button[type=submit]")
    tau = tab.page.locator(".field[data-field='tau']")
    tau.locator(".error:not(:empty)").wait_for()
    assert "invalid" in (tau.get_attribute("class") or "")
    assert tau.locator(".error").inner_text() == "Input should be greater than or equal to 0"
    gamma = tab.page.locator(".field[data-field='gamma']")
    assert gamma.locator(".error").inner_text() == "Input should be less than 1"
    # the other fields carry no error, and nothing was submitted
    assert tab.page.locator(".field.invalid").count() == 2
    assert "2 invalid field(s)" in tab.page.locator(".form-error").inner_text()
    assert tab.page.locator("#jobs tr", has_text="invalid").count() == 0
    tau.scroll_into_view_if_needed()
    tab.page.screenshot(path=str(shots / "form.png"))
    tab.check(422)


NUMBER = re.compile(r"^(\u2013|-?\d{1,3}(,\d{3})*(\.\d+)?)$")  # 9,737 and 10,814.2, no 1.081e+4


def test_numbers_are_written_alike_and_the_form_shows_the_services_bounds_whole(
    tab, client, trained, shots
):
    wait_for(client, trained["id"])
    tab.open()
    tab.live()
    tab.page.wait_for_selector(f"#jobs tr[data-job-id='{trained['id']}']")
    written = tab.page.evaluate(
        """async () => { const { number } = await import('./ui/static/util.js');
             return [number(10814.3, 4), number(9737.2, 4), number(9737), number(12345678),
                     number(1.23456, 4), number(0.000123, 3), number(-1500.5, 3)]; }"""
    )
    assert written == ["10,814", "9,737", "9,737", "12,345,678", "1.235", "0.000123", "-1,501"]
    hv = tab.page.locator("#jobs tbody tr[data-status] td:nth-child(5)").all_inner_texts()
    assert hv and all(NUMBER.match(text) for text in hv), hv
    # a long job's curves: the episode ticks whole, with separators (10,000, not 10k)
    ticks = tab.page.evaluate(
        """async () => { const { curves } = await import('./ui/static/charts.js');
             const element = document.createElement('div');
             element.style.width = '900px';
             document.body.append(element);
             const values = Array.from({ length: 2000 }, (_, i) => 20000 + i);
             await curves(element, [{ label: 'long', episodes: 12000, stride: 6,
                                      hypervolumes: values, probes: [] }]);
             const said = [...element.querySelectorAll('.xtick text, .ytick text')]
               .map((t) => t.textContent);
             element.remove();
             return said; }"""
    )
    assert "10,000" in ticks and any(re.match(r"^2\d,\d{3}$", t) for t in ticks), ticks
    assert all(NUMBER.match(text.replace("\u2212", "-")) for text in ticks), ticks

    tab.page.click("#new-job summary")
    tab.page.click("#submit-form details summary")  # every setting
    properties = client.get("/openapi.json").json()["components"]["schemas"]["TrainConfig"]
    hints = tab.page.locator("#submit-form .field[data-field] small.hint")
    for hint in hints.all():
        field = hint.evaluate("h => h.closest('.field').dataset.field")
        # shown whole: nothing cut off below its box
        assert hint.evaluate("h => h.scrollHeight <= h.clientHeight + 1"), field
        if field in properties["properties"]:
            assert hint.inner_text().startswith(properties["properties"][field]["description"])
    hint = tab.page.locator(".field[data-field='episodes'] small.hint").inner_text()
    assert hint.endswith("(≥ 1, ≤ 1,000,000)")  # MOFQL_MAX_EPISODES, not the core's 10,000,000
    hint = tab.page.locator(".field[data-field='seed'] small.hint").inner_text()
    assert hint.endswith("(≥ 0, ≤ 9,223,372,036,854,775,807)")  # 2^63 - 1 exactly
    tab.page.locator("#submit-form").screenshot(path=str(shots / "form-hints.png"))
    tab.check()


def test_cancel_works_from_the_page(tab, client):
    job = submit(client, LONG, name="to cancel")
    tab.open()
    tab.live()
    row = _row(tab, job["id"])
    tab.page.wait_for_selector(f"#jobs tr[data-job-id='{job['id']}'][data-status='running']")
    row.locator("button[data-action='cancel']").click()
    tab.page.wait_for_selector(f"#jobs tr[data-job-id='{job['id']}'][data-status='cancelled']")
    answer = client.get(f"/v1/jobs/{job['id']}").json()
    assert answer["status"] == "cancelled" and answer["cancel_requested"] is True
    # a cancelled job offers resume and delete, not cancel
    assert row.locator("button[data-action='resume']").count() == 1
    assert row.locator("button[data-action='cancel']").count() == 0
    tab.check()


def test_the_page_loads_from_the_service_alone_and_filters(tab, client, trained, shots):
    wait_for(client, trained["id"])
    tab.open()
    tab.live()
    tab.page.wait_for_selector(f"#jobs tr[data-job-id='{trained['id']}']")
    assert tab.page.evaluate("typeof window.Plotly") == "object"  # the bundled plotly.js
    listed = client.get("/v1/jobs").json()["items"]
    assert tab.page.locator("#jobs tbody tr").count() == len(listed)
    tab.page.select_option("#status-filter", "cancelled")
    tab.page.wait_for_function(
        "() => [...document.querySelectorAll('#jobs tbody tr[data-status]')]"
        ".every(r => r.dataset.status === 'cancelled')"
    )
    cancelled = [j for j in listed if j["status"] == "cancelled"]
    assert tab.page.locator("#jobs tbody tr[data-status]").count() == len(cancelled)
    tab.page.select_option("#status-filter", "")
    tab.page.fill("#name-filter", "h10")
    tab.page.wait_for_function(
        "() => document.querySelectorAll('#jobs tbody tr[data-status]').length === 1"
    )
    assert _row(tab, trained["id"]).count() == 1
    tab.check()
    # every request went to the service, and the page itself forbids any other
    assert all(urlsplit(url.removeprefix("blob:")).netloc == tab.netloc for _, url in tab.requests)
    policy = httpx.get(tab.service.url).headers["content-security-policy"]
    assert "connect-src 'self'" in policy


def test_the_job_page_draws_its_learning_curves(tab, client, trained, shots):
    job = wait_for(client, trained["id"])
    tab.open(f"#/jobs/{job['id']}")
    tab.page.wait_for_selector("#curves .main-svg")
    tab.page.wait_for_selector("#curves[data-episodes='60']", state="attached")
    # read in one request of at most 2000 values, however long the job: no metrics page
    curve_reads = [url for _, url in tab.requests if f"/v1/jobs/{job['id']}/curve" in url]
    assert curve_reads and "points=2000" in curve_reads[0]
    assert not [url for _, url in tab.requests if "/metrics" in url]
    # the four panels: global hypervolume's moving mean and three probe series
    assert tab.page.locator("#curves .cartesianlayer > .subplot").count() == 4
    config = tab.page.locator("table.config tr", has_text="n_rays")
    assert "10" in config.inner_text()
    tab.page.wait_for_selector("table.evaluation", state="attached")
    assert tab.page.locator("table.evaluation tbody tr").count() == 28
    # the quality cards, with the NEU against the planner as the API has it
    neu = tab.page.locator(".figure", has_text="normalised expected utility")
    assert neu.count() == 1
    served = job["quality"]["normalised_expected_utility"]
    assert neu.locator("strong").inner_text() == f"{served:.3f}"
    assert "of the planner's; higher is better" in neu.locator("small").inner_text()
    # its attempts, as the API lists them: the worker, the episode it began at, the result
    attempts = client.get(f"/v1/jobs/{job['id']}/attempts").json()["items"]
    tab.page.wait_for_selector("#attempts tbody tr", state="attached")
    rows = tab.page.locator("#attempts tbody tr")
    assert rows.count() == len(attempts) == job["attempts"]
    for row, attempt in zip(rows.all(), attempts, strict=True):
        assert row.get_attribute("data-result") == attempt["result"] == "succeeded"
        assert attempt["worker_id"] in row.inner_text()
    tab.shot(shots, "job")
    tab.check()


def _rollout(client, job_id: str, state: dict, theta: float, phi: float) -> list[list[float]]:
    answer = client.post(
        f"/v1/policies/{job_id}/rollout", json={"state": state, "theta": theta, "phi": phi}
    )
    assert answer.status_code == 200, answer.text
    return [[t["evader"]["x"], t["evader"]["y"]] for t in answer.json()["trajectory"]]


def _drawn(tab: Tab) -> tuple[list[list[float]], dict, float, float]:
    path = tab.page.locator("#evader-path")
    return (
        json.loads(path.get_attribute("data-points")),
        json.loads(path.get_attribute("data-state")),
        float(path.get_attribute("data-theta")),
        float(path.get_attribute("data-phi")),
    )


def test_the_explorer_draws_the_rollout_of_the_preference_and_the_start(
    tab, client, trained, shots
):
    job = wait_for(client, trained["id"])
    tab.open(f"#/explore/{job['id']}")
    tab.page.wait_for_selector("#arena[data-drawn]", state="attached")
    first, state, theta, phi = _drawn(tab)
    assert math.isclose(theta, math.pi / 4, abs_tol=1e-3) and math.isclose(
        phi, math.pi / 4, abs_tol=1e-3
    )
    assert first == _rollout(client, job["id"], state, theta, phi)

    # a slider moved: theta to 0 (obstacle only), by the keyboard as a user would
    tab.page.focus("#theta")
    tab.page.keyboard.press("Home")
    tab.page.wait_for_selector("#evader-path[data-theta='0']", state="attached")
    moved, state, theta, phi = _drawn(tab)
    assert moved == _rollout(client, job["id"], state, 0.0, phi)
    tab.page.focus("#phi")
    tab.page.keyboard.press("End")  # phi = pi/2
    tab.page.wait_for_function(
        "() => Math.abs(document.getElementById('evader-path').dataset.phi - Math.PI / 2) < 1e-9"
    )
    tab.page.keyboard.press("Home")
    tab.page.focus("#theta")
    tab.page.keyboard.press("End")  # theta = pi/2, phi = 0: evade only
    tab.page.wait_for_function(
        "() => { const d = document.getElementById('evader-path').dataset;"
        " return Math.abs(d.theta - Math.PI / 2) < 1e-9 && Number(d.phi) === 0; }"
    )
    evade, state, theta, phi = _drawn(tab)
    assert evade == _rollout(client, job["id"], state, theta, phi)
    assert moved != first or evade != first, "the path did not change with the preference"

    # the evader dragged to (3, 2) on the arena
    box = tab.page.locator("#evader circle").bounding_box()
    target = tab.page.evaluate(
        """() => { const svg = document.getElementById('arena');
                   const g = svg.querySelector('g'); const p = svg.createSVGPoint();
                   p.x = 3; p.y = 2; const q = p.matrixTransform(g.getScreenCTM());
                   return [q.x, q.y]; }"""
    )
    tab.page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    tab.page.mouse.down()
    tab.page.mouse.move(*target, steps=8)
    tab.page.mouse.up()
    tab.page.wait_for_function(
        "() => { const s = JSON.parse(document.getElementById('evader-path').dataset.state);"
        " return Math.abs(s.evader.x - 3) < 0.05 && Math.abs(s.evader.y - 2) < 0.05; }"
    )
    tab.page.wait_for_timeout(500)  # the last of the drag's changes drawn
    dragged, state, theta, phi = _drawn(tab)
    assert dragged == _rollout(client, job["id"], state, theta, phi)
    outcome = client.post(
        f"/v1/policies/{job['id']}/rollout", json={"state": state, "theta": theta, "phi": phi}
    ).json()
    assert tab.page.inner_text("#rollout-outcome") == outcome["outcome"]
    assert tab.page.inner_text("#rollout-steps") == str(outcome["steps"])

    # the fired rules and the steering there, as act answers them
    act = client.post(
        f"/v1/policies/{job['id']}/act", json={"state": state, "theta": theta, "phi": phi}
    ).json()
    tab.page.wait_for_function(
        "(n) => document.querySelectorAll('#rules table.rules tbody tr').length === n",
        arg=len(act["rules"]),
    )
    assert tab.page.inner_text("#steering").startswith(f"{act['steering']:.4f} rad")
    # the 3-D front at that state, the picked ray marked
    tab.page.wait_for_selector("#front[data-chosen] .gl-container", state="attached")
    chosen = int(tab.page.get_attribute("#front", "data-chosen"))
    assert 0 <= chosen < 10
    # for the picture: the target-only preference, and a drag of the slider from there
    tab.page.click("text=target only")
    tab.page.wait_for_function(
        "() => Number(document.getElementById('evader-path').dataset.phi) === Math.PI / 2"
    )
    tab.page.focus("#phi")
    for _ in range(15):
        tab.page.keyboard.press("ArrowLeft")
    tab.page.wait_for_timeout(800)
    tab.shot(shots, "explorer")
    tab.check()


def _inside(box: dict, outer: dict, slack: float = 0.5) -> bool:
    return (
        box["x"] >= outer["x"] - slack
        and box["y"] >= outer["y"] - slack
        and box["x"] + box["width"] <= outer["x"] + outer["width"] + slack
        and box["y"] + box["height"] <= outer["y"] + outer["height"] + slack
    )


def _ink_at_the_edges(png: bytes, strip: int = 3) -> int:
    """Pixels of text or lines (dark) within `strip` pixels of the picture's edges: what a
    label cut by the edge leaves there."""
    image = Image.open(io.BytesIO(png)).convert("L")
    width, height = image.size
    pixels = image.load()
    edges = [(x, y) for x in range(width) for y in (*range(strip), *range(height - strip, height))]
    edges += [(x, y) for y in range(height) for x in (*range(strip), *range(width - strip, width))]
    return sum(pixels[x, y] < 160 for x, y in edges)


def test_the_explorer_says_what_it_shows(tab, client, trained, shots):
    """The preset buttons set both angles and their labels; the arena has ticks in metres;
    the rules table says how many of the policy's rules fire; the 3-D front's axis titles
    show whole."""
    job = wait_for(client, trained["id"])
    tab.open(f"#/explore/{job['id']}")
    tab.page.wait_for_selector("#arena[data-drawn]", state="attached")
    # evade only by the keyboard (theta pi/2, phi 0), then the target-only button
    tab.page.focus("#theta")
    tab.page.keyboard.press("End")
    tab.page.focus("#phi")
    tab.page.keyboard.press("Home")
    tab.page.wait_for_function("() => document.getElementById('evader-path').dataset.phi === '0'")
    tab.page.click("text=target only")
    tab.page.wait_for_function(
        "() => Number(document.getElementById('evader-path').dataset.phi) === Math.PI / 2"
    )
    shown = tab.page.locator(".slider output").all_inner_texts()
    assert shown[:2] == ["1.571 rad (90.0°)", "1.571 rad (90.0°)"]  # theta, phi
    assert tab.page.inner_text("#weights") == "weights: evade 0.00, target 1.00, obstacle 0.00"

    # ticks every 2 m of the 10 m arena, on both axes, named, all within the picture
    config = TrainConfig.from_stored(job["config"])
    for axis in ("x", "y"):
        ticks = tab.page.locator(f"#arena-axes text[data-axis='{axis}']")
        assert ticks.evaluate_all(TEXTS) == ["0", "2", "4", "6", "8", "10"]
    titles = tab.page.locator("#arena-axes text.axis-title")
    assert titles.evaluate_all(TEXTS) == ["x (m)", "y (m)"]
    arena = tab.page.locator("#arena").bounding_box()
    for text in tab.page.locator("#arena-axes text").all():
        assert _inside(text.bounding_box(), arena), text.text_content()

    # the fired rules, counted against every rule of the policy's grid
    state = json.loads(tab.page.get_attribute("#evader-path", "data-state"))
    act = client.post(
        f"/v1/policies/{job['id']}/act",
        json={"state": state, "theta": math.pi / 2, "phi": math.pi / 2},
    ).json()
    tab.page.wait_for_function(
        "(n) => document.querySelectorAll('#rules table.rules tbody tr').length === n",
        arg=len(act["rules"]),
    )
    count = tab.page.inner_text("#rules-count")
    assert count.startswith(
        f"{len(act['rules'])} of {config.rule_count():,} rules fire at this state"
    )
    assert "the others have strength 0 here" in count

    # the 3-D front: no axis title (nor tick label) cut by the edges of its scene, the
    # WebGL canvas it is drawn in; the legend beside it, within the plot
    tab.page.wait_for_selector("#front[data-chosen] .gl-container canvas", state="attached")
    tab.page.wait_for_timeout(500)  # the WebGL frame drawn
    tab.page.mouse.move(0, 0)  # no hover label, no mode bar
    scene = tab.page.locator("#front .gl-container canvas")
    assert _ink_at_the_edges(scene.screenshot()) == 0
    front = tab.page.locator("#front").bounding_box()
    assert _inside(tab.page.locator("#front .legend").bounding_box(), front)
    tab.shot(shots, "explorer-labels")
    tab.check()


def test_a_sweep_shows_its_cells_and_figure_live_and_is_cancelled_from_the_page(tab, client, shots):
    done = client.post(
        "/v1/sweeps", json={"base": TINY, "grid": {"tau": [1.0, 5.0]}, "name": "tau"}
    ).json()
    tab.open(f"#/sweeps/{done['id']}")
    tab.live()
    tab.page.wait_for_selector("#cells tbody tr[data-status]")
    assert tab.page.locator("#cells tbody tr").count() == 2
    tab.page.wait_for_function(ALL_CELLS, arg="succeeded")
    tab.page.wait_for_selector("#sweep-figure")
    tab.page.wait_for_function("() => document.getElementById('sweep-figure').naturalWidth > 0")
    tab.shot(shots, "sweep")

    running = client.post(
        "/v1/sweeps", json={"base": LONG, "grid": {"seed": [1, 2, 3]}, "name": "long"}
    ).json()
    tab.open(f"#/sweeps/{running['id']}")
    tab.page.wait_for_selector("#cells tbody tr[data-status='running']")
    tab.page.click("button[data-action='cancel-sweep']")
    tab.page.wait_for_function(ALL_CELLS, arg="cancelled")
    assert client.get(f"/v1/sweeps/{running['id']}").json()["done"] is True
    tab.open("#/sweeps")
    tab.page.wait_for_selector(f"#sweeps tr[data-sweep-id='{done['id']}']")
    tab.page.wait_for_selector(f"#sweeps tr[data-sweep-id='{running['id']}']")
    tab.check(409)  # the figure before a cell had succeeded


def test_compare_shows_the_differing_fields_and_the_curves_overlaid(tab, client, shots):
    one = submit(client, {**TINY, "tau": 1.0, "episodes": 120}, name="tau 1")
    two = submit(client, {**TINY, "tau": 5.0, "episodes": 120}, name="tau 5")
    for job in (one, two):
        wait_for(client, job["id"])
    busy = submit(client, {**TINY, "episodes": 5000}, name="training")
    tab.open()
    tab.live()
    for job in (one, two):
        _row(tab, job["id"]).locator("input[type=checkbox]").check()
    # the list as it looks with a job training: the picture of the jobs page
    progress = _row(tab, busy["id"]).locator(".progress")
    tab.page.wait_for_function(
        "(e) => Number(e.dataset.episode) > 0", arg=progress.element_handle(), timeout=120_000
    )
    tab.shot(shots, "jobs")
    client.post(f"/v1/jobs/{busy['id']}/cancel")
    tab.page.click("text=compare ticked")
    tab.page.wait_for_selector("#diff table.diff")
    assert set(
        tab.page.locator("#diff tr[data-field]").evaluate_all("rs => rs.map(r => r.dataset.field)")
    ) == {"tau"}
    tab.page.wait_for_selector("#compare-curves[data-runs='2'] .main-svg")
    assert tab.page.locator("#compare-curves .cartesianlayer > .subplot").count() == 4
    tab.shot(shots, "compare")
    tab.check()


def test_a_sweeps_cells_show_their_quality_and_their_values_in_the_jobs_list(tab, client, shots):
    name = "<b>tau</b>"
    sweep = client.post(
        "/v1/sweeps", json={"base": TINY, "grid": {"tau": [1.0, 5.0]}, "name": name}
    ).json()
    tab.open(f"#/sweeps/{sweep['id']}")
    tab.live()
    tab.page.wait_for_selector("#cells tbody tr[data-status]")
    tab.page.wait_for_function(ALL_CELLS, arg="succeeded")
    sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
    for cell in sweep["cells"]:
        row = tab.page.locator(f"#cells tr[data-job-id='{cell['job_id']}']")
        quality = cell["quality"]
        neu = row.locator("td[data-column='NEU']").inner_text()
        assert neu == f"{quality['normalised_expected_utility']:.3f}"
        target = row.locator("td[data-column='target only: target']").inner_text()
        assert target == f"{100 * quality['target_only_target_rate']:.1f}%"
    header = tab.page.locator("#cells th", has_text="final global HV")
    assert "not how the policy plays" in header.get_attribute("title")
    tab.page.wait_for_function("() => document.getElementById('sweep-figure')?.naturalWidth > 0")
    tab.shot(shots, "sweep-quality")

    # the list: the name above the id, as text
    tab.open("#/sweeps")
    cell = tab.page.locator(f"#sweeps tr[data-sweep-id='{sweep['id']}'] td").first
    cell.wait_for()
    assert cell.inner_text() == f"{name}\n{sweep['id']}"
    # the jobs list: each cell's job named by its values, the sweep's name as text
    tab.open()
    tab.live()
    for value, cell in zip(("1", "5"), sweep["cells"], strict=True):
        link = _row(tab, cell["job_id"]).locator("td.name a").first
        link.wait_for()
        assert link.inner_text() == f"{name} · tau={value}"
    assert tab.page.locator("#jobs b").count() == 0
    tab.check()


def test_compare_smooths_every_job_over_one_window(tab, client, shots):
    """Two runs of one config, 40 and 100 episodes: the same values for their first 40
    episodes, and so the same moving mean over them (a twentieth of 40: 2 episodes)."""
    short, long = (
        wait_for(client, submit(client, {**TINY, "episodes": n}, name=f"{n} episodes")["id"])
        for n in (40, 100)
    )
    values = [
        client.get(f"/v1/jobs/{job['id']}/curve").json()["global_hypervolume"]
        for job in (short, long)
    ]
    assert values[1][:40] == values[0]
    tab.open(f"#/compare?jobs={short['id']},{long['id']}")
    tab.page.wait_for_selector("#compare-curves[data-runs='2'] .main-svg")
    drawn = tab.page.evaluate(
        """() => document.getElementById('compare-curves').data
             .filter((t) => t.xaxis === 'x').map((t) => [t.x, t.y])"""
    )
    (short_x, short_y), (long_x, long_y) = drawn
    assert short_x[0] == 1 and long_x[: len(short_x)] == short_x
    assert long_y[: len(short_y)] == short_y
    title = tab.page.locator("#compare-curves .annotation-text").first.text_content()
    assert "moving mean of 2 episodes, every job's" in title
    tab.shot(shots, "compare-window")
    tab.check()


@pytest.mark.parametrize(
    ("page", "drawn"), [("docs", "#swagger-ui .opblock-summary"), ("redoc", "redoc .menu-content")]
)
def test_the_api_docs_render_under_a_policy_that_forbids_frames(tab, page, drawn):
    """/docs and /redoc draw the API from this origin alone under a Content-Security-Policy
    (no frame around them, no script but theirs): every operation listed; what the policy
    refuses is another host's alone (ReDoc's "powered by" logo from cdn.redoc.ly)."""
    answer = tab.page.goto(f"{tab.service.url}/{page}")
    policy = answer.headers["content-security-policy"]
    assert "frame-ancestors 'none'" in policy and "'unsafe-inline'" not in policy.split(";")[1]
    tab.page.wait_for_selector(drawn)
    if page == "docs":
        assert tab.page.locator("#swagger-ui .opblock-summary").count() >= 20
    refused = [e for e in tab.errors if "violates the following Content Security Policy" in e]
    assert all(re.search(r"'https://(?!127\.0\.0\.1)[^']+'", e) for e in refused), refused
    tab.errors = [e for e in tab.errors if e not in refused]
    tab.check()


def test_names_with_html_show_as_text_in_the_compare_legend(tab, client):
    """The chart library reads a subset of HTML in a trace's name: a name with a link and
    bold text shows its characters, makes no link and sets nothing bold."""
    names = ['<a href="https://example.com/">link</a>', "<b>bold</b> & <br>broken"]
    jobs = [wait_for(client, submit(client, {**TINY, "episodes": 3}, name=n)["id"]) for n in names]
    tab.open(f"#/compare?jobs={','.join(job['id'] for job in jobs)}")
    tab.page.wait_for_selector("#compare-curves[data-runs='2'] .main-svg")
    legend = tab.page.locator("#compare-curves .legend .legendtext")
    shown = legend.evaluate_all("ts => ts.map(t => t.textContent)")
    assert shown == [f"{job['id']} ({name})" for job, name in zip(jobs, names, strict=True)]
    assert tab.page.locator("#compare-curves a").count() == 0
    assert tab.page.locator("#compare-curves .legend tspan[style*='bold']").count() == 0
    tab.check()


def test_with_tokens_on_no_data_shows_before_a_token_is_given(browser, service, client, shots):
    known = [job["id"] for job in client.get("/v1/jobs").json()["items"]]
    if not known:  # run alone: a job to be hidden, then shown
        known = [wait_for(client, submit(client, name="hidden")["id"])["id"]]
    # the jobs made before tokens belong to none: an admin token (or a read-only one) sees them
    created = service.command("token", "create", "--name", "ui", "--admin")
    token = created.stdout.strip().splitlines()[-1]
    tab = Tab(browser, service)
    answers: list[tuple[str, int]] = []
    tab.page.on(
        "response", lambda r: answers.append((r.url, r.status)) if "/v1/" in r.url else None
    )
    try:
        tab.open()
        tab.page.wait_for_selector("#token-form")
        assert tab.page.locator("#jobs").count() == 0
        text = tab.page.inner_text("body")
        assert not any(job_id in text for job_id in known)
        assert answers and all(status == 401 for _, status in answers), answers
        tab.shot(shots, "token")
        tab.page.fill("#token", "mofql_not-a-token")
        tab.page.click("#token-form button")
        tab.page.wait_for_selector("#token-form .error")
        assert "not valid" in tab.page.inner_text("#token-form .error")
        assert all(status == 401 for _, status in answers), answers
        tab.page.fill("#token", token)
        tab.page.click("#token-form button")
        tab.page.wait_for_selector(f"#jobs tr[data-job-id='{known[0]}']")
        tab.live()  # the event stream, with the header, is open too
        stored = tab.page.evaluate(
            "() => [sessionStorage.getItem('mofql.token'), localStorage.length, document.cookie]"
        )
        assert stored == [token, 0, ""]
        # another tab has no token: it asks again
        other = tab.context.new_page()
        other.goto(service.url)
        other.wait_for_selector("#token-form")
        assert other.locator("#jobs").count() == 0
        other.close()
        tab.check(401)
    finally:
        tab.close()
        service.command("token", "auth", "off")


def test_a_read_only_token_sees_the_jobs_and_its_writes_are_refused_by_the_api(
    browser, service, client
):
    busy = submit(client, LONG, name="busy")
    wait_for(client, busy["id"], until=("running",))
    token = service.command("token", "create", "--name", "viewer", "--read-only").stdout
    token = token.strip().splitlines()[-1]
    tab = Tab(browser, service)
    try:
        tab.open()
        tab.page.fill("#token", token)
        tab.page.click("#token-form button")
        row = _row(tab, busy["id"])
        row.locator("button[data-action='cancel']").click()
        note = tab.page.locator("#notice .note.error")
        note.wait_for()
        assert "read-only scope" in note.inner_text()
        headers = {"Authorization": f"Bearer {token}"}
        job = client.get(f"/v1/jobs/{busy['id']}", headers=headers).json()
        assert job["status"] == "running" and job["cancel_requested"] is False
        tab.check(401, 403)  # the first visit asks without a token
    finally:
        tab.close()
        service.command("token", "auth", "off")
        client.post(f"/v1/jobs/{busy['id']}/cancel")
