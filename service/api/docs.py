"""/docs (Swagger UI) and /redoc with their assets served from an installed package.

A robot fleet's network often has no internet, so nothing is loaded from a CDN: the
JavaScript and CSS come from the ``fastapi-offline`` wheel's static folder. ReDoc's
bundle hard-codes one outside URL (the "API docs by Redocly" logo); ``/redoc`` gets a copy
of the bundle with that logo as an inline image instead (a route ahead of the static mount).
"""

from __future__ import annotations

from importlib import resources

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

__all__ = ["ASSETS_URL", "install_docs"]

ASSETS_URL = "/static/docs"
REDOC_LOGO_URL = "https://cdn.redoc.ly/redoc/logo-mini.svg"
# a small grey square, inline: the sidebar keeps its layout and the browser asks no one
INLINE_LOGO = (
    "data:image/svg+xml,%3Csvg xmlns='http://www.w3.org/2000/svg' viewBox='0 0 16 16'%3E"
    "%3Crect width='16' height='16' fill='%23888'/%3E%3C/svg%3E"
)


def install_docs(app: FastAPI) -> None:
    assets = resources.files("fastapi_offline") / "static"
    redoc_js = (assets / "redoc.standalone.js").read_bytes().replace(REDOC_LOGO_URL.encode(), INLINE_LOGO.encode())

    @app.get(f"{ASSETS_URL}/redoc.standalone.js", include_in_schema=False)
    async def redoc_bundle() -> Response:
        return Response(redoc_js, media_type="text/javascript", headers={"Cache-Control": "public, max-age=86400"})

    app.mount(ASSETS_URL, StaticFiles(directory=str(assets)), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(
            openapi_url=f"{root}{app.openapi_url}",
            title=f"{app.title} - Swagger UI",
            swagger_js_url=f"{root}{ASSETS_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{root}{ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
        )

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_redoc_html(
            openapi_url=f"{root}{app.openapi_url}",
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{root}{ASSETS_URL}/redoc.standalone.js",
            redoc_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
            with_google_fonts=False,
        )
