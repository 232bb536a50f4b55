"""/healthz and /readyz against the real service: a worker reports ready only once it has
loaded (or compiled) every kernel a job runs."""

from __future__ import annotations

import time
from pathlib import Path

import httpx

from tests.service import Service, submit, wait_for


def _files(directory: Path) -> set[Path]:
    return {p for p in directory.rglob("*") if p.is_file()}


def test_readyz_waits_for_the_workers_to_warm_up_and_the_first_job_compiles_nothing(tmp_path):
    cache = tmp_path / "numba-cache"  # empty: the worker compiles every kernel, as after an install
    # and no plans cached either (else the warm-up reads its plan and never plans)
    plans = tmp_path / "plans"
    service = Service(tmp_path, workers=1, NUMBA_CACHE_DIR=str(cache), MOFQL_PLAN_CACHE=str(plans))
    service.start(wait=False)
    try:
        warming = None
        deadline = time.monotonic() + 300
        while True:
            assert time.monotonic() < deadline, service.log.read_text()[-3000:]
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

        compiled = _files(cache)
        assert compiled, "the warm-up wrote no compiled kernels"
        with service.client() as client:
            # the defaults with probes and the evaluation, and the paper preset's other inputs
            for preset in ("default", "paper"):
                job = wait_for(client, submit(client, {"episodes": 4}, preset=preset)["id"])
                assert job["status"] == "succeeded"
                assert client.get(f"/v1/jobs/{job['id']}/evaluation").status_code == 200
        assert _files(cache) == compiled  # nothing compiled after ready
    finally:
        service.stop()
