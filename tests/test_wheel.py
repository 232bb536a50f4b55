"""The wheel is the product. Built from what the image's build stage copies and installed with
its `server` extra into a new virtual environment, then run from outside the checkout with
none of it on the path, it migrates a new database, serves, and trains a job: once at the
versions of requirements.lock (as the image installs it), once with every requirement of the
core and the server at the lowest version pyproject.toml allows. Each install is also where
/readyz is seen to wait for the worker's first compile of the kernels, after which a job
compiles nothing. The image itself is not built here (no container engine): the
Dockerfile's sources and the lock it installs from are checked instead."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import time
import tomllib
from importlib.metadata import distributions
from pathlib import Path

import httpx
import pytest
from packaging.requirements import Requirement
from packaging.utils import NormalizedName, canonicalize_name
from packaging.version import Version

from mofql.policy import Policy, game_state
from server.db import head_revision
from server.testing import ServeProcess
from tests.service import submit, wait_for

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = ROOT / "Dockerfile"
LOCK = ROOT / "requirements.lock"
IMAGE_EXTRAS = ("server", "postgres", "ray")  # what the Dockerfile installs


def _copies() -> list[tuple[int, list[str]]]:
    """The Dockerfile's COPY instructions from the build context: (stage, sources)."""
    copies, stage = [], -1
    for line in DOCKERFILE.read_text().splitlines():
        words = line.split()
        if words[:1] == ["FROM"]:
            stage += 1
        elif words[:1] == ["COPY"] and not any(w.startswith("--from=") for w in words):
            copies.append((stage, [w for w in words[1:-1] if not w.startswith("--")]))
    return copies


def _lock() -> dict[NormalizedName, Version]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            assert canonicalize_name(name) not in pins, f"{name} pinned twice"
            pins[canonicalize_name(name)] = Version(version)
    return pins


def _needs(site: Path, name: str, extras: frozenset[str]) -> dict[NormalizedName, str]:
    """Every distribution that `name[extras]` needs, itself included, as installed in `site`:
    name -> version (the dependencies' markers evaluated for this interpreter)."""
    installed = {
        canonicalize_name(dist.metadata["Name"]): dist for dist in distributions(path=[str(site)])
    }
    needed: dict[NormalizedName, str] = {}
    todo, seen = [(canonicalize_name(name), extras)], set()
    while todo:
        key, wanted = todo.pop()
        if (key, wanted) in seen:
            continue
        seen.add((key, wanted))
        dist = installed[key]
        needed[key] = dist.version
        for line in dist.requires or ():
            requirement = Requirement(line)
            marker = requirement.marker
            if marker is None or any(marker.evaluate({"extra": e}) for e in wanted or {""}):
                todo.append((canonicalize_name(requirement.name), frozenset(requirement.extras)))
    return needed


def _without_checkout() -> dict[str, str]:
    """This process's environment, with no source tree on the path."""
    return {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}


def _requirements(*extras: str) -> list[Requirement]:
    """The core's requirements and those of `extras`, as pyproject.toml states them."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = project["dependencies"] + [
        line for extra in extras for line in project["optional-dependencies"][extra]
    ]
    return [Requirement(line) for line in lines]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the image's build stage's sources: a build in the
    checkout would reuse its build/ folder, whose stale files go into the wheel."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"
    source.mkdir()
    for stage, sources in _copies():
        for name in sources if stage == 0 else ():
            if (ROOT / name).is_dir():
                ignore = shutil.ignore_patterns("__pycache__")
                shutil.copytree(ROOT / name, source / name, ignore=ignore)
            else:
                shutil.copy2(ROOT / name, source / name)
    command = [sys.executable, "-m", "pip", "--quiet", "wheel", "--no-deps", source, "-w", work]
    subprocess.run(command, check=True, env=_without_checkout(), timeout=600)
    (built,) = work.glob("mofql-*.whl")
    return built


def _install(wheel: Path, directory: Path, constraints: Path) -> Path:
    """A new virtual environment in `directory` holding the wheel and its `server` extra,
    constrained by `constraints`."""
    run = {"check": True, "cwd": directory, "env": _without_checkout(), "timeout": 900}
    subprocess.run([sys.executable, "-m", "venv", "venv"], **run)
    python = directory / "venv" / "bin" / "python"
    command = [python, "-m", "pip", "--quiet", "install", "-c", constraints, f"{wheel}[server]"]
    subprocess.run(command, **run)
    return directory / "venv"


@pytest.fixture(scope="module")
def locked_venv(wheel, tmp_path_factory) -> Path:
    """The wheel installed as the image installs it: at the versions of requirements.lock."""
    return _install(wheel, tmp_path_factory.mktemp("locked"), LOCK)


@pytest.fixture(scope="module")
def floors_venv(wheel, tmp_path_factory) -> Path:
    """The wheel installed with every requirement of the core and the `server` extra at the
    lowest version pyproject.toml allows (what they need in turn: any version)."""
    directory = tmp_path_factory.mktemp("floors")
    floors = [
        f"{requirement.name}=={spec.version}"
        for requirement in _requirements("server")
        for spec in requirement.specifier
        if spec.operator == ">="
    ]
    assert len(floors) == len(_requirements("server")), "a requirement without a floor"
    (directory / "floors.txt").write_text("\n".join(floors) + "\n")
    return _install(wheel, directory, directory / "floors.txt")


@pytest.mark.slow
@pytest.mark.parametrize("install", ["locked_venv", "floors_venv"])
def test_the_installed_wheel_migrates_serves_and_trains_a_job(install, tmp_path, request):
    venv = request.getfixturevalue(install)
    scripts = venv / "bin"
    run = {"cwd": tmp_path, "env": _without_checkout(), "capture_output": True, "text": True}
    where = subprocess.run(
        [scripts / "python", "-c", "import mofql, server; print(mofql.__file__, server.__file__)"],
        **run,
    )
    paths = [Path(path) for path in where.stdout.split()]
    assert len(paths) == 2 and all(path.is_relative_to(venv) for path in paths), where

    database = tmp_path / "upgraded.db"
    upgraded = subprocess.run(
        [scripts / "mofql", "db", "upgrade", "--database-url", f"sqlite:///{database}"], **run
    )
    assert upgraded.returncode == 0, upgraded.stderr
    head = head_revision()
    assert f"database at revision {head} (head {head})" in upgraded.stdout

    # on a new database of its own, which it migrates; a fresh install compiles the kernels
    # before the worker is ready (one to four minutes), and its first jobs compile nothing
    cache = tmp_path / "numba-cache"  # empty, as after an install
    plans = tmp_path / "plans"  # no plans cached either (else the warm-up never plans)
    settings = {"NUMBA_CACHE_DIR": str(cache), "MOFQL_PLAN_CACHE": str(plans)}
    service = ServeProcess(tmp_path, workers=1, mofql=scripts / "mofql", env=settings)
    try:
        service.start(wait=False)
        _wait_ready_seeing_the_warm_up(service)
        compiled = _files(cache)
        assert compiled, "the warm-up wrote no compiled kernels"
        with httpx.Client(base_url=service.url, timeout=30) as client:
            # the defaults with probes and the evaluation, and the paper preset's other inputs
            for preset in ("default", "paper"):
                config = {"episodes": 4, "eval_starts": 2}
                done = wait_for(client, submit(client, config, preset=preset)["id"], timeout=300)
                assert done["status"] == "succeeded", done
                assert client.get(f"/v1/jobs/{done['id']}/evaluation").status_code == 200
            assert _files(cache) == compiled  # nothing compiled after ready
            job = wait_for(client, submit(client)["id"], timeout=300)
            assert job["status"] == "succeeded", job
            evaluation = client.get(f"/v1/jobs/{job['id']}/evaluation")
            assert evaluation.status_code == 200 and evaluation.json()["headline"]
            download = client.get(f"/v1/policies/{job['id']}/download")
            assert download.status_code == 200
    finally:
        service.stop()
    policy = Policy.from_bytes(download.content)
    state = game_state(evader=(1.0, 5.0, 0.0), pursuer=(3.0, 1.0))
    assert math.isfinite(policy.act(policy.observe(state), theta=math.pi / 4, phi=math.pi / 4))


def _files(directory: Path) -> set[Path]:
    return {p for p in directory.rglob("*") if p.is_file()}


def _wait_ready_seeing_the_warm_up(service: ServeProcess, timeout: float = 600) -> None:
    """Until /readyz answers 200, having said meanwhile (a 503) that the one worker is
    warming up; /healthz answers 200 all along."""
    warming = None
    deadline = time.monotonic() + timeout
    while True:
        assert time.monotonic() < deadline, service.said()[-3000:]
        try:
            answer = httpx.get(f"{service.url}/readyz", timeout=2)
        except httpx.TransportError:
            time.sleep(0.1)
            continue
        if answer.status_code == 200:
            break
        assert answer.status_code == 503
        if "warming up" in answer.json()["checks"]["workers"]:
            warming = answer.json()
        time.sleep(0.2)
    assert warming is not None, "never seen warming up"
    assert warming["checks"]["workers"] == "none ready, 1 warming up"
    assert "workers: none ready, 1 warming up" in warming["detail"]
    assert httpx.get(f"{service.url}/healthz").status_code == 200
    assert answer.json()["checks"]["workers"] == "1 ready"


@pytest.mark.slow  # a venv installed from the lock
def test_the_lock_pins_all_that_the_installed_server_extra_needs(locked_venv):
    (site,) = (locked_venv / "lib").glob("python3.*/site-packages")
    needed = _needs(site, "mofql", frozenset({"server"}))
    pins = _lock()
    assert [name for name in needed if name not in pins] == ["mofql"]
    assert {
        name: (version, str(pins[name]))
        for name, version in needed.items()
        if name in pins and Version(version) != pins[name]
    } == {}


def test_the_dockerfile_copies_files_of_the_checkout():
    sources = [name for _, names in _copies() for name in names]
    assert "requirements.lock" in sources
    assert [name for name in sources if not (ROOT / name).exists()] == []


def test_the_lock_pins_each_requirement_of_the_image_within_its_bounds():
    requirements = _requirements(*IMAGE_EXTRAS)
    pins = _lock()
    outside = {
        str(requirement): str(pins.get(canonicalize_name(requirement.name)))
        for requirement in requirements
        if canonicalize_name(requirement.name) not in pins
        or not requirement.specifier.contains(pins[canonicalize_name(requirement.name)])
    }
    assert outside == {}
    assert f"[{','.join(IMAGE_EXTRAS)}]" in DOCKERFILE.read_text()
