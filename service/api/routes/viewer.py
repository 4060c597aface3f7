"""The viewer page at ``/``: static HTML + JS shipped in the package, no CDN."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

STATIC = Path(__file__).resolve().parents[2] / "static"

router = APIRouter()


@router.get("/", include_in_schema=False)
async def index() -> FileResponse:
    return FileResponse(STATIC / "index.html", media_type="text/html")


def install_viewer(app: FastAPI) -> None:
    """``/`` and ``/static/*`` (viewer.js, viewer.css)."""
    app.include_router(router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
