"""The interactive docs work offline: /docs (Swagger UI) and /redoc load every asset from
the service itself, and GET / leads to them."""

from __future__ import annotations

import re
from urllib.parse import urljoin, urlsplit

import pytest

# every URL a page refers to: in an attribute (src, href, spec-url) or in its script
REFERENCE = re.compile(r"""(?:src|href|spec-url)=["']([^"']+)["']|\burl:\s*'([^']+)'""")


def _references(html: str) -> list[str]:
    return [attribute or script for attribute, script in REFERENCE.findall(html)]


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_docs_pages_load_only_from_the_service(service, client, page):
    answer = client.get(page)
    assert answer.status_code == 200 and answer.headers["content-type"].startswith("text/html")
    html = answer.text
    # no request to another host: no absolute URL at all in the page
    assert re.findall(r"https?://", html) == []
    references = _references(html)
    assert "/openapi.json" in references
    assert any(r.endswith(".js") for r in references), references
    for reference in references:
        url = urljoin(f"{service.url}{page}", reference)
        assert urlsplit(url).netloc == urlsplit(service.url).netloc, reference
        asset = client.get(url)
        assert asset.status_code == 200, reference
        assert asset.content, reference
    if page == "/docs":
        # Swagger UI would otherwise send the document's URL to validator.swagger.io
        assert '"validatorUrl": null' in html


def test_the_front_door_is_the_dashboard_and_it_links_the_docs(client):
    answer = client.get("/", follow_redirects=False)
    assert answer.status_code == 200 and answer.headers["content-type"].startswith("text/html")
    assert 'src="ui/static/app.js"' in answer.text
    assert 'href="docs"' in answer.text or 'href="/docs"' in answer.text
