"""Command-line options generated from config dataclasses: a default lives in one place.

Each field becomes `--field-name` (or the flag given for it) with the field's type, its
default and, as help, the docstring written under it (a dataclass's own or one it inherits, so a
command's options can be made of shared pieces). `tuple[X, ...]` fields take one or more values
(one that defaults to `()` may also be given again, each time adding to the list), `tuple[X, X]`
exactly two, `bool` fields are switches, and fields typed `X | None` default to None. A field
given a parse-time check (`option(parse=whole_number(1))` for a count, or `parsers` here) is
refused with its bad value named before any work starts: some dataclasses check their fields only
when built, some not at all, and an error then can come late or from deep inside. `option` also
carries a field's flag, choices and metavar, so a command's own dataclass says everything once.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import math
import textwrap
import types
import typing
from dataclasses import MISSING, field, fields, is_dataclass
from typing import Any, Callable


def option(
    default: Any = MISSING,
    *,
    parse: Callable[[str], Any] | None = None,
    choices: tuple[Any, ...] | None = None,
    flag: str | None = None,
    metavar: str | None = None,
) -> Any:
    """A dataclass field that also says how the command line reads it: `parse` checks each value
    while parsing, `choices` limits it, `flag` replaces `--field-name`, `metavar` names it in --help."""
    given = {"parse": parse, "choices": choices, "flag": flag, "metavar": metavar}
    return field(default=default, metadata={k: v for k, v in given.items() if v is not None})


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each annotated field of a dataclass (the one-line string after it),
    including the fields it inherits (a subclass's own docstring wins)."""
    docs: dict[str, str] = {}
    for base in reversed(cls.__mro__):
        if is_dataclass(base) and "__dataclass_fields__" in vars(base):
            docs.update(_own_docs(base))
    return docs


def _own_docs(cls: type) -> dict[str, str]:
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
        if len(args) == 2 and args[1] is Ellipsis and default == ():
            return {"type": args[0], "nargs": "+", "action": "extend"}  # repeatable: each adds to the list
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
    replaces the type that parses a field's value (each value, for a tuple); `flags`, `choices` and
    `parsers` given here win over the field's own `option(...)`."""
    docs, hints = field_docs(cls), typing.get_type_hints(cls)
    for f in fields(cls):
        if f.name in skip or (only is not None and f.name not in only):
            continue
        said = {**f.metadata, **{k: given[f.name] for k, given in (("flag", flags), ("choices", choices), ("parse", parsers)) if given and f.name in given}}
        default = (defaults or {}).get(f.name, _default(f))
        flag = said.get("flag", "--" + f.name.replace("_", "-"))
        parser.add_argument(flag, dest=f.name, **_keywords(hints[f.name], default, docs.get(f.name, ""), flag, said))


def _keywords(kind: Any, default: Any, help_text: str, flag: str, said: dict[str, Any]) -> dict[str, Any]:
    """argparse's keywords for one field: its type and default, its help, and what `option` said."""
    keywords = _argument(kind, default)
    if default is MISSING:
        keywords["required"] = True
    else:
        keywords["default"] = list(default) if keywords.get("action") == "extend" else default  # extend adds to a list
        if not (default is None or default is False or default == () or default == ""):
            help_text += f" (default: {_shown(default)})"
    if "choices" in said:
        keywords["choices"] = said["choices"]
    if "parse" in said:
        keywords["type"] = said["parse"]
    if "choices" not in keywords and keywords.get("action") in (None, "extend"):
        keywords["metavar"] = said.get("metavar", flag.lstrip("-").replace("-", "_").upper())
    keywords["help"] = help_text or None
    return keywords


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
