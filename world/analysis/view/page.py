"""The replay page: ``page.html`` (hand-written canvas + JavaScript, no library, no network) with the
view document inlined as JSON. The file opens from disk in any current browser."""
from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from world.analysis.view.data import build_view

PLACEHOLDER = "/*__VIEW_DATA__*/"


def template() -> str:
    return resources.files("world.analysis.view").joinpath("page.html").read_text(encoding="utf-8")


def render_page(doc: dict) -> str:
    """The page with ``doc`` inlined (``</`` escaped so no string can close the script element)."""
    blob = json.dumps(doc, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    page = template()
    if PLACEHOLDER not in page:
        raise RuntimeError("page.html lost its data placeholder")
    return page.replace(PLACEHOLDER, blob, 1)


def write_view(run_dir: Path, out: Path | None = None, *, dt: float = 1.0) -> Path:
    """Write the replay page of ``run_dir`` (default ``RUN_DIR/view.html``); returns its path."""
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "view.html"
    html = render_page(build_view(run_dir, dt=dt))
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(out)
    return out
