"""The policies of recent queries, kept in memory so that act, rollout and front do no
database work once a policy is warm; bounded by the bytes of their Q-tables."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable

from mofql.policy import Policy


class PolicyCache:
    """The policies of recent queries, least recently used dropped first, holding at most
    `budget` bytes of Q-tables (a policy larger than the budget is answered, not kept).
    `load(job_id)` gives a job's policy file (`server.policies.service.policy_file`), or
    raises the problem that it has none."""

    def __init__(self, load: Callable[[str], bytes], budget: int) -> None:
        self.load, self.budget = load, budget
        self._policies: OrderedDict[str, Policy] = OrderedDict()
        self._held = 0
        self._lock = threading.Lock()

    def warm(self, job_id: str) -> Policy | None:
        """The policy if it is in memory (no lock: a dict read is atomic)."""
        return self._policies.get(job_id)

    def get(self, job_id: str) -> Policy:
        with self._lock:
            policy = self._policies.get(job_id)
            if policy is not None:
                self._policies.move_to_end(job_id)
                return policy
        policy = Policy.from_bytes(self.load(job_id), source=f"the policy of job {job_id}")
        size = policy_bytes(policy)
        with self._lock:
            if size <= self.budget and job_id not in self._policies:
                self._policies[job_id] = policy
                self._held += size
                while self._held > self.budget:
                    _, dropped = self._policies.popitem(last=False)
                    self._held -= policy_bytes(dropped)
        return policy

    def forget(self, job_id: str) -> None:
        """Drop the policy of a deleted job, so no query answers it from memory."""
        with self._lock:
            policy = self._policies.pop(job_id, None)
            if policy is not None:
                self._held -= policy_bytes(policy)

    @property
    def held_bytes(self) -> int:
        return self._held


def policy_bytes(policy: Policy) -> int:
    """The memory a loaded policy holds: its Q-tables and their caches."""
    return sum(array.nbytes for array in policy.tables)
