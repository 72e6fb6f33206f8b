"""Command-line options generated from config dataclasses: a default lives in one place.

Each field becomes `--field-name` (or the flag given for it) with the field's type, its
default and, as help, the docstring written under it. `tuple[X, ...]` fields take one or more
values, `tuple[X, X]` exactly two, `bool` fields are switches, and fields typed `X | None`
default to None. A field given a parse-time check in `parsers` (e.g. `whole_number(1)` for a count)
is refused with its bad value named before any work starts: some dataclasses check their fields
only when built, some not at all, and an error then can come late or from deep inside.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import math
import textwrap
import types
import typing
from dataclasses import MISSING, fields
from typing import Any, Callable


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each annotated field of a dataclass (the one-line string after it)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, after in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str):
                docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def _default(f) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return MISSING


def _shown(value: Any) -> str:
    if isinstance(value, (tuple, list)):
        return " ".join(str(v) for v in value)
    return str(value)


def whole_number(at_least: int) -> Callable[[str], int]:
    """An argparse type: an integer >= `at_least`; anything else is refused, the bad value named."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"got {text!r}; expected a whole number >= {at_least}") from None
        if value < at_least:
            raise argparse.ArgumentTypeError(f"got {value}; expected a whole number >= {at_least}")
        return value

    return parse


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0 (a rate, a timeout); anything else is refused, the bad value named."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a number > 0") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"got {text}; expected a finite number > 0")
    return value


def _argument(kind: Any, default: Any) -> dict[str, Any]:
    """argparse keywords for a field of type `kind`."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        (kind,) = [a for a in args if a is not type(None)]
        origin, args = typing.get_origin(kind), typing.get_args(kind)
    if kind is bool:
        return {"action": argparse.BooleanOptionalAction if default is True else "store_true"}
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": args[0], "nargs": "+"}
        return {"type": args[0], "nargs": len(args)}
    return {"type": kind}


def add_fields(
    parser: argparse.ArgumentParser,
    cls: type,
    *,
    only: tuple[str, ...] | None = None,
    skip: tuple[str, ...] = (),
    flags: dict[str, str] | None = None,
    defaults: dict[str, Any] | None = None,
    choices: dict[str, tuple[Any, ...]] | None = None,
    parsers: dict[str, Callable[[str], Any]] | None = None,
) -> None:
    """Add one option per field of dataclass `cls` (in field order). `defaults` replaces a field's
    default on this command only; a field without a default becomes a required option; `parsers`
    replaces the type that parses a field's value (each value, for a tuple)."""
    docs, hints = field_docs(cls), typing.get_type_hints(cls)
    flags, defaults, choices, parsers = flags or {}, defaults or {}, choices or {}, parsers or {}
    for f in fields(cls):
        if f.name in skip or (only is not None and f.name not in only):
            continue
        default = defaults.get(f.name, _default(f))
        keywords = _argument(hints[f.name], default)
        help_text = docs.get(f.name, "")
        if default is MISSING:
            keywords["required"] = True
        else:
            keywords["default"] = default
            if default is not None and default is not False:
                help_text += f" (default: {_shown(default)})"
        if f.name in choices:
            keywords["choices"] = choices[f.name]
        if f.name in parsers:
            keywords["type"] = parsers[f.name]
        flag = flags.get(f.name, "--" + f.name.replace("_", "-"))
        metavar = flag.lstrip("-").replace("-", "_").upper()
        if "choices" not in keywords and "action" not in keywords:
            keywords["metavar"] = metavar
        parser.add_argument(flag, dest=f.name, help=help_text or None, **keywords)


def from_args(cls: type, args: argparse.Namespace, **given: Any) -> Any:
    """An instance of `cls` from the parsed options its fields added (lists become tuples), plus `given`."""
    values = {}
    for f in fields(cls):
        if f.name in given:
            values[f.name] = given[f.name]
        elif hasattr(args, f.name):
            value = getattr(args, f.name)
            values[f.name] = tuple(value) if isinstance(value, list) else value
    return cls(**values)


def default_of(function: Callable[..., Any], name: str) -> Any:
    """The default of parameter `name` in `function`'s signature (so the command states it once)."""
    return inspect.signature(function).parameters[name].default
