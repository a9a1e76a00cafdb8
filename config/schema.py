"""Strict TOML table -> frozen dataclass builder, and the way back (resolved config -> TOML text).

``build(cls, table, file=..., where=...)`` checks every key against the dataclass's fields (unknown
keys are errors, with close matches suggested), checks every value against the field's annotation
(or, when annotations cannot be resolved, the type of its default), recurses into nested dataclass
fields, fills missing keys with defaults and lets the dataclass's own ``__post_init__`` validate
the values. Every problem is a :class:`ConfigError` whose text is one line
``"FILE: KEY.PATH: problem"``.

Type rules: ``int`` rejects floats and bools; ``float`` accepts ints (converted) but not bools or
NaN; ``bool`` only bools; ``str`` only strings; ``tuple[T1, T2]`` a list of exactly that length,
``tuple[T, ...]`` a list of any length (elements checked, result a tuple); ``list[T]``,
``dict[str, T]``, ``Literal[...]``, ``X | None`` (absent key = the default) and nested dataclasses
(a table; arrays of tables for ``tuple[Dataclass, ...]``) are supported; ``Any`` is unchecked.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

__all__ = ["ConfigError", "build", "resolve_dataclass", "dump_toml"]


class ConfigError(Exception):
    """A configuration problem; ``str(err)`` is one line ``"FILE: KEY.PATH: problem"``."""

    def __init__(self, file: str, path: str, problem: str) -> None:
        self.file, self.path, self.problem = file, path, " ".join(str(problem).split())
        loc = f"{file}: {path}" if path else f"{file}"
        super().__init__(f"{loc}: {self.problem}")


def _join(where: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{where}[{key}]"
    return f"{where}.{key}" if where else str(key)


def _describe(value: Any) -> str:
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{type(value).__name__} {text}"


def _tname(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # unresolvable forward references: fall back to the defaults' types
        return {}


def _default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return dataclasses.MISSING


def _type_from_default(default: Any) -> Any:
    if default is dataclasses.MISSING or default is None:
        return Any
    if dataclasses.is_dataclass(default) and not isinstance(default, type):
        return type(default)
    if isinstance(default, tuple):
        return tuple[tuple(_type_from_default(v) for v in default)] if default else tuple[Any, ...]  # type: ignore[misc]
    if isinstance(default, (bool, int, float, str)):
        return type(default)
    return Any


def _convert(tp: Any, value: Any, file: str, path: str) -> Any:
    """``value`` checked against type ``tp`` (and converted: lists -> tuples, ints -> floats)."""
    if tp is Any or tp is object:
        return value
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or origin is types.UnionType:
        arms = [a for a in args if a is not type(None)]
        if value is None and len(arms) < len(args):
            return None
        problems = []
        for arm in arms:
            try:
                return _convert(arm, value, file, path)
            except ConfigError as err:
                problems.append(err.problem)
        raise ConfigError(file, path, f"expected {' or '.join(_tname(a) for a in arms)}, got "
                          f"{_describe(value)}")
    if origin is typing.Literal:
        if any(value == a and type(value) is type(a) for a in args):
            return value
        raise ConfigError(file, path, f"must be one of {list(args)}, got {_describe(value)}")
    if tp is bool:
        if type(value) is bool:
            return value
        raise ConfigError(file, path, f"expected bool (true/false), got {_describe(value)}")
    if tp is int:
        if type(value) is int:
            return value
        raise ConfigError(file, path, f"expected int, got {_describe(value)}")
    if tp is float:
        if type(value) is float or type(value) is int:
            if isinstance(value, float) and math.isnan(value):
                raise ConfigError(file, path, "NaN is not allowed")
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(file, path, "must be finite (no inf)")
            return float(value)
        raise ConfigError(file, path, f"expected float, got {_describe(value)}")
    if tp is str:
        if type(value) is str:
            return value
        raise ConfigError(file, path, f"expected string, got {_describe(value)}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build(tp, value, file, path)
    if origin is tuple or tp is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(file, path, f"expected array ({_tname(tp)}), got {_describe(value)}")
        if not args:
            return tuple(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, file, _join(path, i)) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(file, path, f"expected an array of {len(args)} elements, got {len(value)}")
        return tuple(_convert(a, v, file, _join(path, i)) for i, (a, v) in enumerate(zip(args, value)))
    if origin is list or tp is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(file, path, f"expected array, got {_describe(value)}")
        elem = args[0] if args else Any
        return [_convert(elem, v, file, _join(path, i)) for i, v in enumerate(value)]
    if origin is dict or tp is dict or origin is Mapping:
        if not isinstance(value, Mapping):
            raise ConfigError(file, path, f"expected table, got {_describe(value)}")
        kt, vt = args if args else (Any, Any)
        out = {}
        for k, v in value.items():
            out[_convert(kt, k, file, _join(path, str(k)))] = _convert(vt, v, file, _join(path, str(k)))
        return out
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise ConfigError(file, path, f"expected {_tname(tp)}, got {_describe(value)}")
    return value  # an annotation this builder does not know: unchecked


def _build(cls: type, table: Any, file: str, where: str) -> Any:
    if not isinstance(table, Mapping):
        raise ConfigError(file, where, f"expected a table for {cls.__name__}, got {_describe(table)}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in table:
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=3, cutoff=0.6)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else \
                f" (valid keys: {', '.join(sorted(fields))})"
            raise ConfigError(file, _join(where, str(key)), f"unknown key{hint}")
    hints = _hints(cls)
    kwargs = {}
    for name, f in fields.items():
        if name not in table:
            if _default_of(f) is dataclasses.MISSING:
                raise ConfigError(file, _join(where, name), "missing required key")
            continue
        tp = hints.get(name)
        if tp is None or isinstance(tp, str):
            tp = _type_from_default(_default_of(f))
        kwargs[name] = _convert(tp, table[name], file, _join(where, name))
    try:
        return cls(**kwargs)
    except (ValueError, TypeError, ArithmeticError) as err:   # a block's own check, or its arithmetic
        raise ConfigError(file, where or cls.__name__, str(err) or type(err).__name__) from None


def build(cls: type, table: dict, *, file: str, where: str = "") -> Any:
    """An instance of dataclass ``cls`` from TOML table ``table`` (strict; see module doc).

    ``file`` and ``where`` (the dotted key path of ``table`` inside the file, "" for the top level)
    only locate errors.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"{cls!r} is not a dataclass")
    return _build(cls, table, file, where)


# --- resolved config -> plain dict -> TOML -------------------------------------------------------

def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return resolve_dataclass(value)
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _plain(value.tolist())
    if hasattr(value, "__fspath__"):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def resolve_dataclass(obj: Any) -> dict:
    """Dataclass instance -> plain dict (nested tables, lists; ``None`` fields left out)."""
    if not (dataclasses.is_dataclass(obj) and not isinstance(obj, type)):
        raise TypeError(f"{obj!r} is not a dataclass instance")
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
            if f.init and getattr(obj, f.name) is not None}


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_ESC = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _str(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESC:
            out.append(_ESC[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(k: Any) -> str:
    k = str(k)
    return k if _BARE.match(k) else _str(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # shortest repr: round-trips exactly
    if isinstance(v, str):
        return _str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _is_aot(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, Mapping) for x in v)


def _emit(lines: list[str], path: list[str], table: Mapping) -> None:
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _is_aot(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in table.items():
        if isinstance(v, Mapping):
            sub = path + [_key(k)]
            lines.extend(["", f"[{'.'.join(sub)}]"])
            _emit(lines, sub, v)
    for k, v in table.items():
        if _is_aot(v):
            sub = path + [_key(k)]
            for item in v:
                lines.extend(["", f"[[{'.'.join(sub)}]]"])
                _emit(lines, sub, item)


def dump_toml(data: Mapping) -> str:
    """TOML text of ``data`` (nested tables, arrays of tables, floats at repr precision, strings,
    bools, ints, lists). ``tomllib.loads(dump_toml(d)) == d`` for such dicts (tuples become lists)."""
    if not isinstance(data, Mapping):
        raise TypeError("dump_toml needs a mapping")
    lines: list[str] = []
    _emit(lines, [], data)
    text = "\n".join(lines).lstrip("\n")
    return text + "\n" if text else ""
