"""The policies of recent queries, kept in memory so that act, rollout and front do no
database work once a policy is warm; bounded by the bytes of their Q-tables."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import NamedTuple

from mofql.policy import Policy


class PolicyFile(NamedTuple):
    """A job's stored policy file, and the token its job belongs to (`jobs.token_pk`)."""

    data: bytes
    owner: int | None


class Held(NamedTuple):
    """A loaded policy and the token its job belongs to: a query checks the owner from
    memory (`server.deps.get_policy`), as the job's owner never changes."""

    policy: Policy
    owner: int | None


class _Load:
    """One policy being read from the database, which every query that wants it awaits."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.held: Held | None = None
        self.error: BaseException | None = None


class PolicyCache:
    """The policies of recent queries, least recently used dropped first, holding at most
    `budget` bytes of Q-tables, or the one policy last read when it alone is larger (kept
    alone, so that the queries of a policy larger than the budget do not each read it
    again: the memory is at most the budget or one policy, whichever is larger, and the
    submission limit bounds a policy by the API's budget); a budget of 0 keeps none.
    `load(job_id)` gives a job's policy file and its owner
    (`server.policies.service.policy_file`), or raises the problem that it has none; the
    cache asks no token, its caller does. A policy is read once however many queries want
    it at the same time: the first reads it, the others wait for its copy (single flight),
    so concurrent first queries hold one policy's memory, not one each."""

    def __init__(self, load: Callable[[str], PolicyFile], budget: int) -> None:
        self.load, self.budget = load, budget
        self._policies: OrderedDict[str, Held] = OrderedDict()
        self._loading: dict[str, _Load] = {}
        self._held = 0
        self._lock = threading.Lock()

    def warm(self, job_id: str) -> Held | None:
        """The policy if it is in memory (no lock: a dict read is atomic)."""
        return self._policies.get(job_id)

    def get(self, job_id: str) -> Held:
        with self._lock:
            held = self._policies.get(job_id)
            if held is not None:
                self._policies.move_to_end(job_id)
                return held
            loading = self._loading.get(job_id)
            reader = loading is None
            if loading is None:
                loading = self._loading[job_id] = _Load()
        if not reader:
            loading.done.wait()
            if loading.error is not None:
                raise loading.error
            assert loading.held is not None
            return loading.held
        try:
            data, owner = self.load(job_id)
            held = Held(Policy.from_bytes(data, source=f"the policy of job {job_id}"), owner)
        except BaseException as error:
            loading.error = error
            raise
        else:
            loading.held = held
            self._keep(job_id, held)
            return held
        finally:
            with self._lock:
                del self._loading[job_id]
            loading.done.set()

    def _keep(self, job_id: str, held: Held) -> None:
        size = policy_bytes(held.policy)
        with self._lock:
            if self.budget > 0 and job_id not in self._policies:
                self._policies[job_id] = held
                self._held += size
                while self._held > self.budget and len(self._policies) > 1:
                    _, dropped = self._policies.popitem(last=False)
                    self._held -= policy_bytes(dropped.policy)

    def forget(self, job_id: str) -> None:
        """Drop the policy of a deleted job, so no query answers it from memory."""
        with self._lock:
            held = self._policies.pop(job_id, None)
            if held is not None:
                self._held -= policy_bytes(held.policy)

    @property
    def held_bytes(self) -> int:
        return self._held


def policy_bytes(policy: Policy) -> int:
    """The memory a loaded policy holds: its Q-tables and their caches."""
    return sum(array.nbytes for array in policy.tables)
