"""MkDocs hook: the API reference must cover every public name of etmpc.

After the build, the names in the site's ``objects.inv`` (what mkdocstrings rendered) are compared
with the public names of the installed package: every name in a module's ``__all__`` (or, without
one, every non-underscore name the module defines), in every public module (subpackages
included), and every public member of every public class. A public callable without a docstring is reported too. Each miss
is a warning, so ``mkdocs build --strict`` fails on it.
"""

from __future__ import annotations

import importlib
import inspect
import logging
import pkgutil
import re
import types
import zlib
from pathlib import Path

log = logging.getLogger("mkdocs.hooks.api_coverage")


def _inventory(site_dir: str) -> set[str]:
    data = Path(site_dir, "objects.inv").read_bytes()
    body = data.split(b"\n", 4)[4]
    return {line.split(" ", 1)[0] for line in zlib.decompress(body).decode().splitlines() if line}


def _defines(module, name, obj) -> bool:
    if isinstance(obj, types.ModuleType) or type(obj).__module__ == "__future__":
        return False
    owner = getattr(obj, "__module__", None)
    if owner is None or not (inspect.isclass(obj) or callable(obj)):
        return True  # plain data defined here (a constant)
    if owner == "etmpc._core":  # `growth = _core.growth` defines a public name; an import does not
        return re.search(rf"^{name}\s*=\s*_core\.", inspect.getsource(module), re.M) is not None
    return owner == module.__name__


def _public(module) -> list[str]:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n, v in vars(module).items() if not n.startswith("_") and _defines(module, n, v)]
    return [n for n in names if not isinstance(getattr(module, n), types.ModuleType)]


def _members(cls) -> list[str]:
    own = set()
    for klass in cls.__mro__:
        if klass.__module__.startswith("etmpc"):
            own.update(vars(klass))
    own.update(getattr(cls, "__dataclass_fields__", {}))
    names = [n for n in own if not n.startswith("_")]
    if issubclass(cls, BaseException):
        names = [n for n in names if n not in vars(BaseException)]
    return sorted(names)


def on_post_build(config, **kwargs) -> None:
    import etmpc

    documented = _inventory(config["site_dir"])
    # subpackages included (etmpc.experiments.*); a module under a private name is skipped
    modules = ["etmpc"] + sorted(
        m.name
        for m in pkgutil.walk_packages(etmpc.__path__, "etmpc.")
        if not any(part.startswith("_") for part in m.name.split(".")[1:])
    )
    # a documented object may carry any of its paths (etmpc.Decision is etmpc.bounds.Decision)
    by_object: dict[int, set[str]] = {}
    for name in documented:
        mod, _, attr = name.rpartition(".")
        try:
            obj = getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError, ValueError):
            continue
        if callable(obj) or inspect.isclass(obj):
            by_object.setdefault(id(obj), set()).add(name)
    missing, undocumented = [], []
    for mod_name in modules:
        module = importlib.import_module(mod_name)
        for name in _public(module):
            obj, path = getattr(module, name), f"{mod_name}.{name}"
            where = by_object.get(id(obj), set()) | ({path} & documented) if callable(obj) else {path} & documented
            if not where:
                missing.append(path)
                continue
            if callable(obj) and not (obj.__doc__ or "").strip():
                undocumented.append(path)
            if inspect.isclass(obj) and not issubclass(obj, dict):
                for member in _members(obj):
                    if not any(f"{w}.{member}" in documented for w in where):
                        missing.append(f"{path}.{member}")
    for path in sorted(set(missing)):
        log.warning(f"api coverage: {path} is public but not in the API reference")
    for path in sorted(set(undocumented)):
        log.warning(f"api coverage: {path} has no docstring")
