"""One way to declare a parameter: a dataclass field that carries its unit and source.

Every parameter block in the project is a ``@dataclass(frozen=True, kw_only=True)`` whose fields
are made with :func:`param`, so that documentation tables and the config loader can read the unit,
source and description of each field from ``dataclasses.fields(cls)[i].metadata``.
"""
from __future__ import annotations

import dataclasses
from typing import Any


def param(default: Any, unit: str, source: str, doc: str = "", *, choices: tuple | None = None,
          **kwargs: Any) -> Any:
    """A dataclass field with ``unit``, ``source`` and ``doc`` metadata.

    ``choices``: the values a field that names one of a few options may take (its block's
    ``__post_init__`` enforces them; generated tests, tests/test_fuzz_scenarios.py, read them here).
    Mutable defaults (tuples are fine; lists/dicts are not) must use ``default_factory`` via kwargs.
    """
    meta: dict[str, Any] = {"unit": unit, "source": source, "doc": doc}
    if choices is not None:
        meta["choices"] = tuple(choices)
    if "default_factory" in kwargs:
        return dataclasses.field(default_factory=kwargs.pop("default_factory"), metadata=meta, **kwargs)
    return dataclasses.field(default=default, metadata=meta, **kwargs)


def describe(cls: type) -> list[tuple[str, Any, str, str, str]]:
    """Rows ``(name, default, unit, source, doc)`` for a parameter dataclass (for docs and tables)."""
    rows = []
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        rows.append((f.name, default, f.metadata.get("unit", ""), f.metadata.get("source", ""),
                     f.metadata.get("doc", "")))
    return rows


def markdown_table(cls: type) -> str:
    """The parameter table of ``cls`` as Markdown."""
    lines = ["| name | default | unit | source | meaning |", "|---|---|---|---|---|"]
    for name, default, unit, source, doc in describe(cls):
        lines.append(f"| `{name}` | {default!r} | {unit} | {source} | {doc} |")
    return "\n".join(lines)
