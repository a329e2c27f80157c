"""Strict YAML configuration loading onto typed dataclasses.

A config file is YAML. It may name its bases with ``base:``: one file (``base: other.yaml``)
or a list of files (``base: [../model/cpu_tiny.yaml, tasks/lyft2nusc.yaml]``), paths
relative to the file. Inheritance is ONE level deep: a base file has no ``base:`` of its
own (that is an error naming both files), so a run config shows every file it is made of.
Values are merged base by base in the listed order (a later base wins), then the file
itself, then dotted command-line overrides (``optim.lr=1e-4``). The merged tree is then
converted onto the dataclass schema, and every unknown key or wrongly typed value is an
error naming the key, the file (or the command line) it came from, and the closest valid
keys.

This module uses the standard library, PyYAML and hydra-core's override parser.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import types
import typing
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence, TypeVar, get_args, get_origin, get_type_hints

import yaml

from udga.config.errors import CLI_SOURCE, OVERRIDE_USAGE, ConfigError
from udga.config.overrides import parse_override

__all__ = [
    "ConfigError",
    "read_yaml_tree",
    "apply_overrides",
    "from_tree",
    "to_tree",
    "dump_yaml",
    "OVERRIDE_USAGE",
]

T = TypeVar("T")



# ----------------------------------------------------------------------------- reading


def _load_yaml_file(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    text = path.read_text(encoding="utf-8")
    try:
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        raise ConfigError(f"YAML syntax error in {where}: {err.problem}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"YAML error in {path}: {err}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level of a config must be a mapping, got {type(data).__name__}")
    return data


def _merge(dst: dict, src: dict, sources: dict[str, str], origin: str, prefix: str = "") -> None:
    """Merge ``src`` into ``dst`` in place (mappings recursively), recording each leaf's origin."""
    for key, value in src.items():
        if not isinstance(key, str):
            raise ConfigError(f"{origin}: config keys must be strings, got {key!r} under '{prefix or '<root>'}'")
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and isinstance(dst.get(key), dict):
            _merge(dst[key], value, sources, origin, dotted + ".")
        else:
            dst[key] = _deep_copy(value)
            _record(sources, dotted, value, origin)


def _record(sources: dict[str, str], dotted: str, value: Any, origin: str) -> None:
    sources[dotted] = origin
    if isinstance(value, dict):
        for k, v in value.items():
            _record(sources, f"{dotted}.{k}", v, origin)


def _deep_copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_deep_copy(v) for v in value]
    return value


def _base_paths(path: Path, base: Any) -> list[Path]:
    """The files named by ``path``'s ``base:`` value (one path or a list of paths), checked to exist."""
    if base is None:
        return []
    names = [base] if isinstance(base, str) else base
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise ConfigError(f"{path}: 'base' must be a file path or a non-empty list of file paths, got {base!r}")
    files = [Path(n) if os.path.isabs(n) else path.parent / n for n in names]
    for name, file in zip(names, files):
        if not file.is_file():
            raise ConfigError(f"{path}: base config not found: {name} (resolved {file})")
        if file.resolve() == path.resolve():
            raise ConfigError(f"{path}: a config cannot be its own base ({name})")
    resolved = [f.resolve() for f in files]
    twice = sorted({n for n, r in zip(names, resolved) if resolved.count(r) > 1})
    if twice:
        raise ConfigError(f"{path}: 'base' names the same file more than once: {', '.join(twice)}")
    return files


def read_yaml_tree(path: str | os.PathLike, sources: dict[str, str] | None = None) -> dict[str, Any]:
    """Read a config file and its bases into one merged mapping.

    ``base:`` names one file or a list of files (relative to ``path``); they are merged in the
    listed order, then ``path`` itself. A base must not have a ``base:`` of its own: inheritance
    is one level deep (see the module docstring).

    Args:
        path: the YAML file.
        sources: filled with dotted key -> file that set it (for error messages).
    Returns:
        The merged mapping, without the ``base`` key.
    Raises:
        ConfigError: a missing file, a malformed ``base:``, or a base with a ``base:`` of its own
            (the message names both files).
    """
    sources = {} if sources is None else sources
    path = Path(path)
    data = _load_yaml_file(path)
    merged: dict[str, Any] = {}
    for file in _base_paths(path, data.pop("base", None)):
        base_data = _load_yaml_file(file)
        if "base" in base_data:
            raise ConfigError(
                f"{file} is a base of {path} and has a 'base:' of its own ({base_data['base']!r}): inheritance is "
                f"one level deep; name every file in {path}'s 'base:' list instead (base: [a.yaml, b.yaml])")
        _merge(merged, base_data, sources, str(file))
    _merge(merged, data, sources, str(path))
    return merged


_YAML_BOOL_WORDS = {True: ("on", "yes", "true", "y"), False: ("off", "no", "false", "n")}


def _yaml_bool_word(value: bool, choices: tuple) -> Any:
    """YAML 1.1 reads an unquoted ``off`` / ``on`` / ``no`` / ``yes`` as a bool: the one choice of a
    string ``Literal`` so spelled (``train.amp=off``), else ``value`` unchanged."""
    words = [c for c in choices if isinstance(c, str) and c.lower() in _YAML_BOOL_WORDS[value]]
    return words[0] if len(words) == 1 else value


def apply_overrides(tree: dict[str, Any], overrides: Sequence[str], sources: dict[str, str] | None = None) -> dict[str, Any]:
    """Apply dotted ``key=value`` overrides to a mapping (in place; also returned).

    Keys and values are read in hydra's override grammar (:mod:`udga.config.overrides`: ``1e-4``,
    ``true``, ``null``, ``[1, 2]``, ``{a: 1}``, quoted strings); a sweep is an error here.
    """
    sources = {} if sources is None else sources
    for item in overrides:
        key, value = parse_override(item)
        node = tree
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                raise ConfigError(f"override {item!r}: '{'.'.join(parts[:depth + 1])}' is a value, not a section")
            node = child
        node[parts[-1]] = value
        _record(sources, key, value, CLI_SOURCE)
    return tree


# ----------------------------------------------------------------------------- typing


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _is_optional(tp: Any) -> bool:
    return get_origin(tp) in (typing.Union, types.UnionType) and type(None) in get_args(tp)


def _fail(dotted: str, sources: dict[str, str], message: str) -> ConfigError:
    origin = sources.get(dotted)
    if origin is None:
        # a section set as a whole: report the closest recorded ancestor
        parts = dotted.split(".")
        while parts and origin is None:
            parts.pop()
            origin = sources.get(".".join(parts))
    where = f" (from {origin})" if origin else ""
    return ConfigError(f"config key '{dotted}'{where}: {message}")


def _convert(value: Any, tp: Any, dotted: str, sources: dict[str, str]) -> Any:
    """Convert a YAML value onto annotation ``tp``, strictly."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if _is_optional(tp):
        if value is None:
            return None
        inner = [a for a in get_args(tp) if a is not type(None)]
        return _convert(value, inner[0] if len(inner) == 1 else typing.Union[tuple(inner)], dotted, sources)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for arg in get_args(tp):
            try:
                return _convert(value, arg, dotted, sources)
            except ConfigError as err:
                errors.append(str(err))
        raise _fail(dotted, sources, f"expected {_type_name(tp)}, got {value!r}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _fail(dotted, sources, f"expected a section ({tp.__name__}), got {value!r}")
        return _build_dataclass(tp, value, dotted + ".", sources)
    if origin is Literal:
        choices = get_args(tp)
        if isinstance(value, bool) and value not in choices:
            value = _yaml_bool_word(value, choices)
        if value not in choices:
            close = difflib.get_close_matches(str(value), [str(c) for c in choices], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise _fail(dotted, sources, f"must be one of {list(choices)}, got {value!r}{hint}")
        return value
    if origin in (list, tuple, Sequence) or tp in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise _fail(dotted, sources, f"expected a list ({_type_name(tp)}), got {value!r}")
        args = get_args(tp)
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(args) != len(value):
                raise _fail(dotted, sources, f"expected {len(args)} items ({_type_name(tp)}), got {len(value)}")
            items = [_convert(v, a, f"{dotted}[{i}]", sources) for i, (v, a) in enumerate(zip(value, args))]
        else:
            inner = args[0] if args else Any
            items = [_convert(v, inner, f"{dotted}[{i}]", sources) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple or tp is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise _fail(dotted, sources, f"expected a mapping ({_type_name(tp)}), got {value!r}")
        args = get_args(tp)
        vt = args[1] if args else Any
        return {str(k): _convert(v, vt, f"{dotted}.{k}", sources) for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(dotted, sources, f"expected a bool (true/false), got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(dotted, sources, f"expected an int, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str):
                try:  # PyYAML reads '1e-4' (no dot) as a string
                    return float(value)
                except ValueError:
                    pass
            raise _fail(dotted, sources, f"expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _fail(dotted, sources, f"expected a string, got {value!r}")
        return value
    raise _fail(dotted, sources, f"unsupported schema type {_type_name(tp)}")


def _build_dataclass(cls: type[T], tree: dict[str, Any], prefix: str, sources: dict[str, str]) -> T:
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = get_type_hints(cls)
    for key in tree:
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=3, cutoff=0.5)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            valid = ", ".join(sorted(fields))
            raise _fail(f"{prefix}{key}", sources, f"unknown key{hint} (valid keys here: {valid})")
    kwargs = {}
    for name, value in tree.items():
        kwargs[name] = _convert(value, hints[name], f"{prefix}{name}", sources)
    try:
        obj = cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise _fail(prefix.rstrip(".") or "<root>", sources, str(err)) from None
    return obj


def retire_keys(tree: dict[str, Any], retired: Mapping[str, str], sources: dict[str, str], history: bool) -> list[str]:
    """Remove the ``retired`` dotted keys (``{key: what replaces it}``) from ``tree``.

    ``history=False`` (a config a user writes): a retired key is an error that names it, its file and its
    replacement. ``history=True`` (the resolved config of an older run or checkpoint, which recorded the
    key when it still existed): it is removed and returned, for the caller to log.
    """
    dropped = []
    for dotted, why in retired.items():
        *parents, last = dotted.split(".")
        node = tree
        for key in parents:
            node = node.get(key) if isinstance(node, dict) else None
        if not isinstance(node, dict) or last not in node:
            continue
        if not history:
            raise _fail(dotted, {dotted: next((v for k, v in sources.items() if k.startswith(dotted)), "<unknown>")},
                        f"this key is retired: {why}; remove it")
        del node[last]
        dropped.append(dotted)
    return dropped


def retire_values(tree: dict[str, Any], retired: Mapping[str, Mapping[str, str]], sources: dict[str, str],
                  history: bool) -> list[str]:
    """Replace the ``retired`` values (``{dotted key: {old value: value that does the same}}``) of ``tree``, in place.

    ``history=False``: a retired value is an error that names its key, its file and the replacement.
    ``history=True``: it is replaced; the replacements are returned (``"key=old read as new"``) for the caller to log.
    """
    replaced = []
    for dotted, values in retired.items():
        *parents, last = dotted.split(".")
        node = tree
        for key in parents:
            node = node.get(key) if isinstance(node, dict) else None
        value = node.get(last) if isinstance(node, dict) else None
        if not isinstance(value, str) or value not in values:
            continue
        if not history:
            raise _fail(dotted, sources, f"{value!r} is retired: use {values[value]!r}, which does the same")
        node[last] = values[value]
        replaced.append(f"{dotted}={value} read as {values[value]}")
    return replaced


def from_tree(cls: type[T], tree: dict[str, Any], sources: dict[str, str] | None = None) -> T:
    """Build dataclass ``cls`` from a plain mapping, strictly (unknown keys and bad types raise)."""
    return _build_dataclass(cls, tree, "", sources or {})


def to_tree(obj: Any) -> Any:
    """A dataclass config as plain YAML-safe data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_tree(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_tree(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_tree(v) for k, v in obj.items()}
    return obj


def dump_yaml(obj: Any, path: str | os.PathLike | None = None) -> str:
    """Serialise a config to YAML text; write it atomically to ``path`` when given."""
    text = yaml.safe_dump(to_tree(obj), sort_keys=False, default_flow_style=None)
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    return text
