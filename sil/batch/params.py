"""A run's parameters as sweeps and envelope searches see them, validated as ``sil run`` does.

The parameter set is derived, not listed: every :class:`RunConfig` field is a parameter.
A field that ``sil run`` sets from a flag (``--speed`` sets ``speed_kmh``, ``--fault``
sets ``faults``) is validated by building the ``sil run`` command line and parsing it with
``sil run``'s own parser and :func:`sil.cli.run_config_from_args`, so its types, choices,
ranges and defaults are exactly those of ``sil run``. A field without a flag is checked
against its type annotation and set on the RunConfig. A new RunConfig field or ``sil run``
flag becomes a sweep parameter without a change here. ``mode`` is not a parameter: sweeps
and envelopes run in lockstep.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from sil.rig.config import RunConfig

#: RunConfig fields a sweep does not vary.
NOT_SWEPT = frozenset({"mode"})


class SpecError(ValueError):
    """Bad sweep or envelope input; the message is one line for the user."""


@dataclass(frozen=True)
class Param:
    """One run parameter: its RunConfig field, accepted spellings and ``sil run`` flag."""

    field: str
    names: tuple[str, ...]
    flag: str | None
    positional: bool
    choices: tuple[str, ...] | None
    multiple: bool
    annotation: object

    @property
    def numeric(self) -> bool:
        return self.annotation in (float, int) and self.choices is None

    def describe(self) -> str:
        how = "positional" if self.positional else (self.flag or "RunConfig field")
        extra = f" one of {', '.join(self.choices)}" if self.choices else ""
        return f"{self.names[0]} ({how}{extra})"


def _field_for(dest: str, fields: list[str]) -> str | None:
    if dest in fields:
        return dest
    prefixed = [f for f in fields if f.startswith(dest + "_")]
    if len(prefixed) == 1:
        return prefixed[0]
    if dest + "s" in fields:
        return dest + "s"
    return None


@lru_cache(maxsize=1)
def _catalogue() -> tuple[dict[str, Param], dict[str, str]]:
    from sil.cli import run_parser

    hints = typing.get_type_hints(RunConfig)
    fields = [f.name for f in dataclasses.fields(RunConfig)]
    params: dict[str, Param] = {}
    for action in run_parser()._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        field = _field_for(action.dest, fields)
        if field is None or field in NOT_SWEPT or field in params:
            continue
        flag = max(action.option_strings, key=len) if action.option_strings else None
        spellings = [field]
        if flag:
            spellings.append(flag.lstrip("-"))
        spellings.append(action.dest)
        params[field] = Param(
            field=field, names=tuple(dict.fromkeys(spellings)), flag=flag,
            positional=not action.option_strings,
            choices=tuple(action.choices) if action.choices else None,
            multiple=isinstance(action, argparse._AppendAction) or action.nargs in ("*", "+"),
            annotation=hints.get(field))
    for field in fields:
        if field not in params and field not in NOT_SWEPT:
            ann = hints.get(field)
            params[field] = Param(field=field, names=(field,), flag=None, positional=False,
                                  choices=None, multiple=typing.get_origin(ann) is tuple,
                                  annotation=ann)
    aliases = {name: p.field for p in params.values() for name in p.names}
    return params, aliases


def parameters() -> dict[str, Param]:
    """Every sweepable parameter by RunConfig field name."""
    return dict(_catalogue()[0])


def lookup(name: str) -> Param:
    """The parameter called ``name`` (field name, flag name or flag dest)."""
    params, aliases = _catalogue()
    try:
        return params[aliases[name]]
    except KeyError:
        known = ", ".join(sorted("/".join(p.names[:2]) for p in params.values()))
        raise SpecError(f"unknown parameter {name!r}; parameters: {known}") from None


def canonical(values: Mapping[str, object], where: str) -> dict[str, object]:
    """``values`` keyed by RunConfig field (each parameter given at most once)."""
    out: dict[str, object] = {}
    for name, value in values.items():
        try:
            p = lookup(name)
        except SpecError as exc:
            raise SpecError(f"{where}: {exc}") from None
        if p.field in out:
            raise SpecError(f"{where}: parameter {p.field} given twice")
        out[p.field] = value
    return out


def _scalar_text(p: Param, value: object, where: str) -> str:
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise SpecError(f"{where}: {p.names[0]} = {value!r}: expected a "
                        f"{'number' if p.numeric else 'string'}")
    return repr(value) if isinstance(value, float) else str(value)


class _ParseError(Exception):
    pass


def _strict_parser() -> argparse.ArgumentParser:
    from sil.cli import run_parser

    parser = run_parser()

    def fail(message: str) -> typing.NoReturn:
        raise _ParseError(message)

    def leave(status: int = 0, message: str | None = None) -> typing.NoReturn:
        raise _ParseError(message or f"sil run exited ({status})")

    parser.error = fail  # type: ignore[method-assign]
    parser.exit = leave  # type: ignore[method-assign]
    return parser


def _type_ok(ann: object, value: object) -> bool:
    if ann is bool:
        return isinstance(value, bool)
    if ann is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if ann is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if ann is str:
        return isinstance(value, str)
    if typing.get_origin(ann) is tuple:
        return isinstance(value, list | tuple) and all(isinstance(v, str | int | float)
                                                       for v in value)
    return True


def point_config(values: Mapping[str, object], where: str = "point") -> RunConfig:
    """The lockstep RunConfig of one point (parameter name -> value), or SpecError.

    Raises SpecError with a one-line message naming ``where`` and the parameter.
    """
    given = canonical(values, where)
    params = parameters()
    parser = _strict_parser()
    argv: list[str] = []
    maneuver = given.get("maneuver", RunConfig.maneuver)
    rest: dict[str, object] = {}
    for field, value in given.items():
        p = params[field]
        if p.positional:
            continue
        if p.flag is None:
            rest[field] = value
            continue
        action = next(a for a in parser._actions if p.flag in a.option_strings)
        if action.nargs == 0:  # store_true / store_false / store_const
            if not isinstance(value, bool):
                raise SpecError(f"{where}: {p.names[0]} = {value!r}: expected true or false")
            if value == action.const:
                argv.append(p.flag)
            elif value != action.default:
                raise SpecError(f"{where}: {p.names[0]} cannot be {value!r}")
        elif p.multiple:
            items = value if isinstance(value, list | tuple) else [value]
            argv += [f"{p.flag}={_scalar_text(p, v, where)}" for v in items]
        else:
            argv.append(f"{p.flag}={_scalar_text(p, value, where)}")
    if not isinstance(maneuver, str):
        raise SpecError(f"{where}: maneuver = {maneuver!r}: expected a string")
    argv += ["--mode=lockstep", "--", maneuver]
    shown = ", ".join(f"{k}={v!r}" for k, v in given.items())
    try:
        args = parser.parse_args(argv)
    except _ParseError as exc:
        raise SpecError(f"{where} ({shown}): {exc}") from None
    from sil.cli import run_config_from_args

    try:
        cfg = run_config_from_args(args)
    except (ValueError, TypeError) as exc:
        raise SpecError(f"{where} ({shown}): {exc}") from None
    for field, value in rest.items():
        ann = params[field].annotation
        if not _type_ok(ann, value):
            raise SpecError(f"{where}: {field} = {value!r}: expected {ann}")
        if typing.get_origin(ann) is tuple:
            value = tuple(value)  # type: ignore[arg-type]
        try:
            change: dict[str, Any] = {field: value}
            cfg = dataclasses.replace(cfg, **change)
        except (ValueError, TypeError) as exc:
            raise SpecError(f"{where} ({shown}): {exc}") from None
    return cfg
