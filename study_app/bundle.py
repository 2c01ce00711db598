"""Serving the built web bundle (study_app/web/dist/, made by `npm run build`): a page at
``/PREFIX/`` and its files by name from that one folder, never by path."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse, RedirectResponse, Response

DIST = Path(__file__).parent / "web" / "dist"


def serve_bundle(app: FastAPI, prefix: str, page: str, what: str,
                 names: tuple[str, ...] | None = None) -> None:
    """``/`` redirects to ``/prefix/``, which serves ``page``; ``/prefix/NAME`` serves a file of
    the bundle (of ``names`` only, when given). ``what`` names the page in the error when the
    bundle is not built."""
    files = {p.name: p for p in DIST.iterdir() if p.is_file() and (names is None or p.name in names)} \
        if DIST.is_dir() else {}
    no_cache = {"Cache-Control": "no-cache"}

    @app.get("/", include_in_schema=False)
    def root() -> Response:
        return RedirectResponse(f"/{prefix}/")

    @app.get(f"/{prefix}/", include_in_schema=False)
    def index() -> Response:
        if page not in files:
            raise HTTPException(503, f"{what} is not built (run `make` or `npm run build`)")
        return FileResponse(files[page], headers=no_cache)

    @app.get(f"/{prefix}/{{name}}", include_in_schema=False)
    def asset(name: str) -> Response:
        if name not in files:
            raise HTTPException(404, "no such file")
        return FileResponse(files[name], headers=no_cache)
