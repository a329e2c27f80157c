"""Command-line overrides in hydra's grammar, onto udga's strict schema.

``optim.lr=1e-4``, ``data.input_size=[128,352]``, ``data.source={format: nuscenes, root: /d}``,
``data.source.root="/data/my nuscenes"``: hydra-core's override parser reads the key and the value
(ints, floats, bools, ``null``, quoted strings, lists, mappings). The value then goes through the
typed schema (:mod:`udga.config.loader`), which keeps its did-you-mean errors.

A sweep (``loss.overlap_weight=1,5,30``, ``choice(1,5)``, ``range(1,4)``) is only accepted by
:func:`expand_sweeps` (``tools/train.py -m``); everywhere else it is an error that says so.
Hydra's ``+key`` / ``++key`` / ``~key`` forms are errors: the schema has every key, none can be
added or deleted.
"""

from __future__ import annotations

import itertools
import re
from typing import Any, Sequence

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override, OverrideType
from hydra.errors import HydraException

from udga.config.errors import OVERRIDE_USAGE, ConfigError

__all__ = ["parse_override", "expand_sweeps", "sweep_keys", "quote"]

_PARSER = OverridesParser.create()


def _parse(item: str) -> Override:
    if "=" not in item:
        raise ConfigError(f"bad override {item!r}: {OVERRIDE_USAGE}")
    try:
        override = _PARSER.parse_override(item)
    except HydraException as err:
        raise ConfigError(f"bad override {item!r}: {err}; {OVERRIDE_USAGE}") from None
    if override.type is not OverrideType.CHANGE:
        form = {OverrideType.ADD: "+key=value", OverrideType.FORCE_ADD: "++key=value", OverrideType.DEL: "~key"}
        raise ConfigError(f"bad override {item!r}: hydra's {form[override.type]} form adds or deletes a key, but "
                          f"every udga key exists in the schema with a default; write key=value")
    if "@" in override.key_or_group or override.package is not None:
        raise ConfigError(f"bad override {item!r}: config groups and packages (@) are not used by udga; {OVERRIDE_USAGE}")
    return override


def quote(text: str) -> str:
    """``text`` as a quoted value of the grammar that reads back unchanged (paths with ``=``, ``,``,
    quotes or spaces: ``f"train.work_dir={quote(path)}"``). Hydra unescapes only the backslashes
    before a quote or at the end, so only those are doubled."""
    body = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", text)
    body = re.sub(r"(\\+)$", lambda m: m.group(1) * 2, body)
    return f"'{body}'"


def sweep_keys(items: Sequence[str]) -> list[str]:
    """The keys of the items that sweep (``a=1,2``, ``a=choice(1,2)``, ``a=range(1,4)``), in order."""
    return [o.key_or_group for o in map(_parse, items) if o.is_sweep_override()]


def parse_override(item: str) -> tuple[str, Any]:
    """``"optim.lr=1e-4"`` -> ``("optim.lr", 0.0001)``.

    Raises:
        ConfigError: not ``key=value``, a grammar error (hydra's message), an add/delete form,
            or a sweep (which needs ``tools/train.py -m``).
    """
    override = _parse(item)
    if override.is_sweep_override():
        raise ConfigError(f"override {item!r} sweeps several values: run a sweep with `tools/train.py CONFIG -m "
                          f"{item}`, or quote a value that holds a comma ({override.key_or_group}='a,b')")
    return override.key_or_group, override.value()


def expand_sweeps(items: Sequence[str]) -> list[list[str]]:
    """The grid of a multirun: every combination of the sweeps' values, in the order given (the
    last sweep varies fastest), each as a list of single-valued overrides (the fixed ones first).

    ``["optim.lr=1e-3,2e-3", "train.seed=0", "loss.overlap_weight=1,5"]`` ->
    ``[["train.seed=0", "optim.lr=0.001", "loss.overlap_weight=1"], ...]`` (4 points).

    Raises:
        ConfigError: a bad override, an ``interval()`` sweep (it has no finite list of values),
            a key given twice, or no sweep at all.
    """
    fixed: list[str] = []
    axes: list[list[str]] = []
    seen: set[str] = set()
    for item in items:
        override = _parse(item)
        key = override.key_or_group
        if key in seen:
            raise ConfigError(f"override {item!r}: {key} is given twice")
        seen.add(key)
        if not override.is_sweep_override():
            fixed.append(item)
            continue
        if override.value_type.name == "INTERVAL_SWEEP":
            raise ConfigError(f"override {item!r}: interval() has no finite list of values; list them (a=1,2,3) or use range()")
        axes.append([f"{key}={value}" for value in override.sweep_string_iterator()])
    if not axes:
        raise ConfigError("-m (multirun) needs at least one sweep, e.g. loss.overlap_weight=1,5,30")
    return [fixed + list(point) for point in itertools.product(*axes)]
