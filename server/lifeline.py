"""Child processes that die with their parent: the workers and the figure processes."""

from __future__ import annotations

import ctypes
import logging
import sys

log = logging.getLogger("server")

_PR_SET_PDEATHSIG = 1  # prctl(2): the signal this process gets when its parent dies


def signal_on_parent_death(sig: int) -> None:
    """Ask Linux to send `sig` to this process when its parent dies (nothing elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, sig, 0, 0, 0)
    except (OSError, AttributeError):  # no prctl: the caller's own watch still stands
        log.warning("prctl(PR_SET_PDEATHSIG) is not available; polling the parent instead")
