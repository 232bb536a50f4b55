"""Quickstart: train a policy on the service, watch it, and ask it for steering angles.

Start the service first (`make run`), then: .venv/bin/python examples/quickstart.py
The service's URL is MOFQL_URL (default http://127.0.0.1:8000)."""

import math

from client import Client

with Client() as mofql:
    job = mofql.jobs.submit({"episodes": 50, "n_rays": 5, "seed": 1}, name="quickstart")
    job = mofql.jobs.wait(job.id)  # a progress bar on a terminal
    print(f"{job.id}: {job.status}, global hypervolume {job.progress.global_hypervolume:.4f}")

    # the evader at (1, 5) heading east, the pursuer at (3, 1) facing it
    state = ((1.0, 5.0, 0.0), (3.0, 1.0))
    for name, theta, phi in [
        ("evade", math.pi / 2, 0.0),
        ("target", math.pi / 2, math.pi / 2),
        ("obstacle", 0.0, 0.0),
        ("balanced", math.pi / 4, math.pi / 4),
    ]:
        action = mofql.policies.act(job.id, state, theta=theta, phi=phi)
        rollout = mofql.policies.rollout(job.id, state, theta=theta, phi=phi)
        print(
            f"{name:9s} steering {action.steering:+.3f} rad -> {rollout.outcome} "
            f"after {rollout.steps} steps"
        )

    front = mofql.policies.front(job.id)
    print(f"{sum(r.non_dominated for r in front.rays)} of {len(front.rays)} rays on the front")
    mofql.policies.download(job.id, "quickstart-policy.npz")  # mofql.Policy.load reads it
