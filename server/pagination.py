"""Paged lists: one cursor codec and one rule for the page size, for every list route.

A cursor is opaque to clients: the base64 of the position after which the next page
starts (a row's key). A `limit` over what the route allows is a 422 naming `limit` and the
most, never silently cut (docs/api.md, "Pagination")."""

# no `from __future__ import annotations`: FastAPI reads `limit_of`'s annotations, which
# name the closure's `default` and `description`, so they are evaluated where defined
import base64
import binascii
from collections.abc import Callable, Sequence
from typing import Annotated, TypeVar

from fastapi import Depends, Query, Request

from server.problems import field_error, invalid
from server.settings import Settings

T = TypeVar("T")

Cursor = Annotated[str | None, Query(max_length=64, description="from a previous page")]


def encode_cursor(value: int) -> str:
    return base64.urlsafe_b64encode(str(value).encode()).decode().rstrip("=")


def decode_cursor(cursor: str | None) -> int | None:
    """The position a cursor this server gave stands for; a 422 naming `cursor` else."""
    if cursor is None:
        return None
    try:
        value = int(base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode())
        if not 0 <= value < 2**63:  # what the server gives fits a database integer
            raise ValueError(value)
        return value
    except (binascii.Error, ValueError, UnicodeDecodeError):
        raise invalid(
            [field_error(["query", "cursor"], "not a cursor this server gave", "cursor")]
        ) from None


def split_page(rows: Sequence[T], limit: int) -> tuple[Sequence[T], bool]:
    """`rows` read as `limit + 1`: the page, and whether another follows."""
    return rows[:limit], len(rows) > limit


def page_limit(
    default: int, most: Callable[[Settings], int], description: str = "items per page"
) -> Callable[[Request, int], int]:
    """The `limit` query parameter of a list route, as a dependency: `default` when absent,
    at least 1, at most `most(settings)`."""

    def limit_of(
        request: Request,
        limit: Annotated[int, Query(ge=1, description=description)] = default,
    ) -> int:
        # the settings from the app itself: server.deps imports the services, which import
        # this module for its cursors
        top = most(request.app.state.settings)
        if limit > top:
            raise invalid([field_error(["query", "limit"], f"at most {top}", "limit")])
        return limit

    return limit_of


JobsLimit = Annotated[int, Depends(page_limit(50, lambda s: s.max_page_size, "jobs per page"))]
SweepsLimit = Annotated[int, Depends(page_limit(20, lambda s: s.max_page_size, "sweeps per page"))]
# an episode's metrics are small: a page holds up to 10,000 (more if the page size allows)
MetricsLimit = Annotated[
    int,
    Depends(page_limit(10_000, lambda s: max(10_000, s.max_page_size), "episodes per page")),
]
