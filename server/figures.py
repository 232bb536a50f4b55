"""Figures as PNG answers. matplotlib is the optional `plot` extra: without it a figure
route answers 501 saying how to install it. pyplot is not thread-safe, so figures are
drawn one at a time."""

from __future__ import annotations

import threading
from collections.abc import Callable
from types import ModuleType
from typing import Any

from fastapi.responses import Response

from server.problems import Problem

PNG: dict[int | str, dict[str, Any]] = {200: {"content": {"image/png": {}}}}
_lock = threading.Lock()


def figure_response(draw: Callable[[ModuleType], Any]) -> Response:
    """Draw with `mofql.plots` and answer the PNG."""
    from mofql import plots

    with _lock:
        try:
            data = plots.png(draw(plots))
        except plots.FiguresUnavailable as error:
            raise Problem(501, "Not Implemented", str(error), "urn:mofql:figures") from None
    return Response(data, media_type="image/png")
