"""Griffe extension for etmpc's API reference (loaded by mkdocs.yml; not part of the package).

1. ``growth = _core.growth`` in ``etmpc.bounds`` (and the like) is an assignment, which griffe
   would document as an attribute holding an expression. Each such name becomes an alias of the
   compiled object, so the reference shows the function or class with its Rust doc comment
   (read from ``__doc__`` by inspection) and the signature of ``_core.pyi``.
2. The docstrings keep Sphinx roles (:class:`~etmpc.LSSVR`), which read well in ``help()``.
   They become Markdown cross-references here (checked by ``mkdocs build --strict``: a reference
   that does not resolve is a warning); references outside etmpc become code.
3. ``r*`` (the reference) and ``x̂_N`` would start Markdown emphasis: the asterisk, and an
   underscore after a combining mark, are escaped outside code.
5. A compiled class's ``__new__`` signature (from ``_core.pyi``) is shown as the class
   signature, and the stub's private type aliases are spelled out.
4. Module constants assigned together (``POS_MAX, V_MAX, W_MAX = 10.0, 2.0, 2.0``), which griffe
   skips, become attributes (with the string that follows as their docstring).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import griffe

_ROLE = re.compile(r":(?:class|meth|func|mod|data|attr|exc|obj):`(~?)([\w.]+)`")
_EXTERNAL = {
    "concurrent", "distributed", "dask", "numpy", "np", "sklearn", "scipy", "casadi", "matplotlib", "tqdm",
    "builtins", "os", "RuntimeError", "ValueError", "TypeError", "AttributeError", "MemoryError", "Exception",
    "KeyError", "NotImplementedError", "str", "float", "int", "bool", "dict", "list", "tuple",
}  # fmt: skip
# the stub's private aliases, in words
_READABLE = {
    "_Floats": "Sequence[float] | NDArray[float64]",
    "_Array": "NDArray[float64]",
    "_System": "PythonSystem",
    "npt.ArrayLike": "ArrayLike",
}
_STAR = re.compile(r"(?<=[\w)])\*(?![*\w])")
# x̂_N: an underscore after a combining mark (the hat) would open Markdown emphasis
_HAT_UNDERSCORE = re.compile(r"(?<=[\u0300-\u036f])_")


def _role(match: re.Match, pkg: griffe.Module) -> str:
    short, target = match.group(1), match.group(2)
    shown = target.rsplit(".", 1)[-1] if short else target
    if target.split(".", 1)[0] in _EXTERNAL:
        return f"`{shown}`"
    if target.startswith(f"{pkg.name}."):
        # etmpc.Constants.radii: a member reached through a re-export; link its canonical path
        try:
            target = pkg[target[len(pkg.name) + 1 :]].canonical_path
        except (KeyError, griffe.AliasResolutionError):
            pass  # left as written: the build reports it
    return f"[`{shown}`][{target}]"


def _escape(text: str) -> str:
    return _HAT_UNDERSCORE.sub(r"\\_", _STAR.sub(r"\\*", text))


def _markdown(text: str, pkg: griffe.Module) -> str:
    out, fenced = [], False
    for line in text.splitlines():
        stripped = line.lstrip()
        if stripped.startswith("```"):
            fenced = not fenced
        if fenced or stripped.startswith((">>>", "...")):
            out.append(line)
            continue
        parts = re.split(r"(``.*?``|`[^`]*`)", _ROLE.sub(lambda m: _role(m, pkg), line))
        # outside code spans only (the odd parts are code)
        out.append("".join(p if i % 2 else _escape(p) for i, p in enumerate(parts)))
    return "\n".join(out)


def _spell_out(func: griffe.Function) -> None:
    for param in func.parameters:
        param.annotation = _READABLE.get(str(param.annotation), param.annotation)
    func.returns = _READABLE.get(str(func.returns), func.returns)


def _walk(obj):
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member)


class EtmpcDocs(griffe.Extension):
    def on_module_members(self, *, node: ast.AST, mod: griffe.Module, **kwargs) -> None:
        body = getattr(node, "body", [])
        for i, stmt in enumerate(body):
            if not (
                isinstance(stmt, ast.Assign)
                and isinstance(stmt.targets[0], ast.Tuple)
                and isinstance(stmt.value, ast.Tuple)
                and len(stmt.targets[0].elts) == len(stmt.value.elts)
            ):
                continue
            following = body[i + 1] if i + 1 < len(body) else None
            doc = None
            if isinstance(following, ast.Expr) and isinstance(getattr(following, "value", None), ast.Constant):
                if isinstance(following.value.value, str):
                    doc = griffe.Docstring(following.value.value, lineno=following.lineno, parent=mod)
            for target, value in zip(stmt.targets[0].elts, stmt.value.elts):
                if isinstance(target, ast.Name) and target.id not in mod.members:
                    mod.set_member(
                        target.id,
                        griffe.Attribute(
                            target.id, value=ast.unparse(value), lineno=stmt.lineno, endlineno=stmt.end_lineno,
                            docstring=doc,
                        ),
                    )  # fmt: skip

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        if pkg.name != "etmpc":
            return
        stub_path = Path(str(pkg.filepath)).parent / "_core.pyi"
        stub = griffe.visit("_core", filepath=stub_path, code=stub_path.read_text(encoding="utf-8"))
        for obj in list(_walk(pkg)):
            if obj.is_module:
                for name, member in list(obj.members.items()):
                    if member.is_alias or not member.is_attribute:
                        continue
                    value = getattr(member, "value", None)
                    if value is not None and str(value).startswith("_core."):
                        target = f"{pkg.name}.{value}"
                        obj.set_member(name, griffe.Alias(name, target, lineno=member.lineno, parent=obj))
            if obj.is_class and obj.parent is not None and obj.parent.name == "_core" and "__init__" not in obj.members:
                # a compiled class is made by __new__, whose signature is in _core.pyi (inspection
                # sees only *args, **kwargs): shown as the class signature (merge_init_into_class)
                new = stub.members.get(obj.name, None)
                new = new.members.get("__new__") if new is not None else None
                if new is not None:
                    params = griffe.Parameters(*list(new.parameters)[1:])
                    init = griffe.Function("__init__", parameters=params, returns="None")
                    obj.set_member("__init__", init)
                    _spell_out(init)
            if obj.is_function and obj.parent is not None and "_core" in obj.path.split("."):
                _spell_out(obj)
            if obj.docstring is not None:
                obj.docstring.value = _markdown(obj.docstring.value, pkg)
