"""numpydoc on calib's public API: every exported function and class is documented,
and what the docstrings say matches the signatures (numpydoc's own validator)."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil

import pytest

import calib

numpydoc_validate = pytest.importorskip("numpydoc.validate")
docscrape = pytest.importorskip("numpydoc.docscrape")

#: numpydoc checks that make a docstring wrong or incomplete (the style checks are ruff's)
FUNCTION_CHECKS = {
    "GL08": "no docstring",
    "PR01": "a parameter is not documented",
    "PR02": "a documented parameter is not in the signature",
    "PR07": "a parameter has no description",
    "RT01": "no Returns section",
    "SS01": "no summary",
}


def public_objects():
    """(qualified name, object) of every function and class named in a calib ``__all__``."""
    seen: dict[int, str] = {}
    modules = [calib] + [
        importlib.import_module(m.name) for m in pkgutil.walk_packages(calib.__path__, "calib.")
    ]
    for mod in modules:
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not getattr(obj, "__module__", "").startswith("calib"):
                continue
            seen.setdefault(id(obj), f"{obj.__module__}.{obj.__qualname__}")
            yield seen[id(obj)], obj


def _returns_something(func) -> bool:
    ann = inspect.signature(func).return_annotation
    return ann not in (None, "None", inspect.Signature.empty) or ann is inspect.Signature.empty


def function_problems(qualname: str, func) -> list[str]:
    res = numpydoc_validate.validate(qualname)
    out = []
    for code, msg in res["errors"]:
        if code not in FUNCTION_CHECKS:
            continue
        if code == "RT01" and not _returns_something(func):
            continue
        out.append(f"{code} {msg}")
    return out


def class_problems(cls) -> list[str]:
    if not (cls.__doc__ or "").strip():
        return ["GL08 no docstring"]
    doc = docscrape.ClassDoc(cls, config={"show_class_members": False})
    items = [item for s in ("Parameters", "Attributes", "Other Parameters") for item in doc[s]]
    documented = {n.strip() for item in items for n in item.name.split(",")}
    undescribed = [item.name for item in items if not "".join(item.desc).strip()]
    if dataclasses.is_dataclass(cls):
        wanted = [f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")]
    else:
        sig = inspect.signature(cls.__init__)
        wanted = [
            p
            for p in list(sig.parameters)[1:]
            if sig.parameters[p].kind not in (inspect.Parameter.VAR_POSITIONAL,)
            and sig.parameters[p].kind is not inspect.Parameter.VAR_KEYWORD
        ]
        if cls.__init__ is object.__init__:
            wanted = []
    missing = [w for w in wanted if w not in documented]
    out = [f"PR01 not documented: {', '.join(missing)}"] if missing else []
    if undescribed:
        out.append(f"PR07 no description: {', '.join(undescribed)}")
    return out


def test_every_public_function_and_class_has_a_complete_numpydoc():
    problems = {}
    count = 0
    for qualname, obj in public_objects():
        count += 1
        found = class_problems(obj) if inspect.isclass(obj) else function_problems(qualname, obj)
        if found:
            problems[qualname] = found
    assert count > 100  # the walk found the API
    assert not problems, "\n".join(f"{k}: {'; '.join(v)}" for k, v in sorted(problems.items()))
