"""Every name udga/adapters/README.md mentions exists: its imports, config keys, functions and modules."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
import typing
from pathlib import Path

from udga.adapters.config import ADAPTER_PRESETS, LOCATIONS, AdapterConfig, LocationTargets
from udga.engine.schema import Config

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "udga" / "adapters" / "README.md").read_text(encoding="utf-8")
MODULES = sorted(p.stem for p in (ROOT / "udga" / "adapters").glob("*.py") if p.stem != "__init__")
# backticked words that name no code of the package: the run suffix, the formula's symbols, a torchvision class,
# method and kind names, the file tools/adapt.py writes
WORDS = {"_dg", "r", "udga", "loss", "Bottleneck", "conv", "linear", "adapter", "ssf", "full_ft", "adapter.pt"}


def _field_type(cls: type, name: str) -> typing.Any:
    fields = {f.name for f in dataclasses.fields(cls)}
    assert name in fields, f"{cls.__name__} has no key {name!r}"
    return typing.get_type_hints(cls)[name]


def _check_key(dotted: str) -> None:
    node: typing.Any = Config
    for part in dotted.split("."):
        if part == "<loc>":
            node = _field_type(node, LOCATIONS[0])
            continue
        node = _field_type(node, part)


def test_the_readme_imports_import():
    block = README.split("```python")[1].split("```")[0]
    lines = [line for line in block.splitlines() if line.startswith(("from ", "import "))]
    assert lines
    for line in lines:
        exec(line, {})  # noqa: S102 - the README's own import lines


def test_the_readme_config_keys_exist():
    keys = set(re.findall(r"(?<![\w.])((?:adapters|loss)\.[\w.<>]*\w>?)", README))
    assert "adapters.method" in keys
    for key in sorted(keys):
        _check_key(key)


def test_the_readme_code_names_exist():
    names = set(re.findall(r"`([A-Za-z_][\w.]*)(?:=\w+)?`", README))
    known = {f.name for cls in (AdapterConfig, LocationTargets) for f in dataclasses.fields(cls)}
    known |= set(ADAPTER_PRESETS) | set(LOCATIONS) | WORDS
    objects = {name: obj for m in MODULES for name, obj in vars(importlib.import_module(f"udga.adapters.{m}")).items()}
    public = set(objects) | {arg for obj in objects.values() if inspect.isfunction(obj)
                             for arg in inspect.signature(obj).parameters}  # and the parameters of its functions
    stale = []
    for name in sorted(names):
        head, _, attr = name.partition(".")
        if attr and head in MODULES:
            ok = hasattr(importlib.import_module(f"udga.adapters.{head}"), attr)
        else:
            ok = name in known or name in public or name.startswith(("udga.", "adapters.", "loss."))
        if not ok:
            stale.append(name)
    assert not stale, f"names in udga/adapters/README.md that the code does not have: {stale}"
