"""The fleet viewer (issue 15): an interactive replay of a run folder as one self-contained HTML
file, a live view of a running fleet over a loopback HTTP server, and videos (mp4/gif).

    from world.analysis.view import write_view
    write_view(run_dir, out=None) -> Path        # RUN_DIR/view.html by default
"""
from __future__ import annotations

from world.analysis.view.page import render_page, write_view

__all__ = ["render_page", "write_view"]
