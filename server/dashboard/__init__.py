"""The web dashboard: `GET /` is its page, `/ui/static/...` its own scripts and style, and
`/ui/vendor/plotly-<version>.min.js` the plotly.js that the `plotly` package ships (the
`server` extra), so the page loads nothing from another host. The page and its assets are
public; every piece of data it shows comes from the /v1 routes, with the bearer token the
user typed (kept in the tab's sessionStorage), so it sees no more than the API lets it.
See docs/dashboard.md."""

from __future__ import annotations

import functools
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

from server import problems

STATIC = Path(__file__).resolve().parent / "static"

# The page may load and connect to its own origin only (and draw blobs: figures, downloads).
# Plotly sets inline styles; its WebGL 3-D scatter needs no eval.
POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' blob: data:; connect-src 'self'; font-src 'self'; object-src 'none'; "
    "base-uri 'none'; frame-ancestors 'none'; form-action 'self'"
)


@functools.cache
def plotly_js() -> tuple[str, Path] | None:
    """The version and the path of the plotly.min.js the plotly package ships, if installed."""
    try:
        import plotly
    except ImportError:
        return None
    path = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    return (plotly.__version__, path) if path.is_file() else None


@functools.cache
def _page() -> str:
    html = (STATIC / "index.html").read_text(encoding="utf-8")
    found = plotly_js()
    vendor = f"ui/vendor/plotly-{found[0]}.min.js" if found else "ui/vendor/plotly-missing.js"
    return html.replace("{{PLOTLY}}", vendor)


def install(app: FastAPI) -> None:
    @app.get("/", include_in_schema=False)
    async def dashboard() -> HTMLResponse:
        return HTMLResponse(
            _page(), headers={"Content-Security-Policy": POLICY, "Cache-Control": "no-cache"}
        )

    @app.get("/ui/vendor/{name}", include_in_schema=False)
    async def vendor(name: str, request: Request) -> Response:
        found = plotly_js()
        if found is None or name != f"plotly-{found[0]}.min.js":
            raise problems.Problem(
                404,
                "Not Found",
                "no such asset: plotly.js comes with the plotly package (the server extra: "
                "pip install 'mofql[server]')",
                "urn:mofql:not-found",
            )
        # the name carries the version: a browser may keep it for a year
        return FileResponse(
            found[1],
            media_type="text/javascript",
            headers={"Cache-Control": "public, max-age=31536000, immutable"},
        )

    app.mount("/ui/static", StaticFiles(directory=STATIC), name="dashboard-static")
