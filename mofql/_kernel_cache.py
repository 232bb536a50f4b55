"""Keep numba's on-disk kernel cache honest.

numba (`cache=True`) checks only the source file of the function it loads: a kernel in
`agent.py` that calls one in `pareto.py` keeps its stale compiled copy after `pareto.py`
changes. Before any kernel runs, this drops the package's cached kernels (those of its
subpackages too) whenever any of the package's source differs from the one they were
compiled from (a hash kept beside them).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def drop_stale_kernels() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return  # a cache elsewhere is the user's to manage
    package = Path(__file__).parent
    digest = hashlib.sha256()
    for source in sorted(package.rglob("*.py")):
        name = source.relative_to(package).as_posix()
        digest.update(name.encode() + b"\0" + source.read_bytes())
    cache = package / "__pycache__"
    stamp = cache / "kernels.sha256"
    try:
        if stamp.read_text() == digest.hexdigest():
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for compiled in [*package.rglob("__pycache__/*.nbi"), *package.rglob("__pycache__/*.nbc")]:
            compiled.unlink(missing_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        return  # a read-only install: numba then caches in the user's directory
