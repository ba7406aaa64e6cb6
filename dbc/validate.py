"""Input checks shared by every command line and file loader of the rig.

The house rule for bad input: one line ``PROG: error: WHAT`` on stderr, exit 2, no
traceback, before anything starts. Here: the argparse flavour that prints that one
line (:class:`OneLineParser`), closed numeric ranges that say themselves in ``--help``
and in error messages (:class:`Range`, :func:`ranged`), and a TOML reader whose schema
errors name the file, the key and what was expected (:func:`read_toml`,
:func:`number_at`), and the preset lookup (name or path) of the TOML loaders
(:func:`preset_file`). Lives in ``dbc`` because both processes and the rig use it and
``dbc`` is the one package all of them may import.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn


class InputError(ValueError):
    """Bad user input (a flag, a file): reported in one line, exit 2."""


@dataclass(frozen=True)
class Range:
    """A finite number within [lo, hi] (``lo_open``/``hi_open`` make an end exclusive)."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def __str__(self) -> str:
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{self.lo:g}, {self.hi:g}{right}{unit}"

    def contains(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def check(self, v: float, what: str) -> float:
        if not self.contains(v):
            raise InputError(f"{what}: expected a number in {self}, got {v!r}")
        return v


def ranged(rng: Range, integer: bool = False) -> Callable[[str], float]:
    """An argparse ``type`` that accepts a finite number within ``rng``."""

    def parse(text: str) -> float:
        try:
            v: float = int(text) if integer else float(text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind} in {rng}, got {text!r}") from None
        if not rng.contains(v):
            raise argparse.ArgumentTypeError(f"expected a number in {rng}, got {text!r}")
        return v

    parse.__name__ = "number"
    return parse


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``PROG: error: MESSAGE`` and exit 2.

    ``error_prog`` names the command in the message (subcommands say ``sil``, not
    ``sil run``)."""

    def __init__(self, *args: Any, error_prog: str | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.error_prog = error_prog or self.prog

    def error(self, message: str) -> NoReturn:
        fail(self.error_prog, message)


def fail(prog: str, message: str) -> NoReturn:
    """Print the one-line error and exit 2."""
    line = " ".join(str(message).split())  # one line, whatever the message held
    print(f"{prog}: error: {line}", file=sys.stderr)
    sys.exit(2)


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed one is an InputError."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a TOML file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None


def preset_file(name_or_path: str | Path, folder: Path, what: str) -> Path:
    """The TOML file of a preset: a name without suffix is ``folder/NAME.toml``, else a path.

    ``what`` names the kind in the error (``unknown vehicle preset 'x' (expected default,
    paper or a path to a .toml file)``), which lists the presets ``folder`` holds. A path is
    returned as given: reading it reports a missing or malformed file.
    """
    path = Path(name_or_path)
    if path.suffix:
        return path
    preset = folder / f"{name_or_path}.toml"
    if not preset.exists():
        names = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise InputError(f"unknown {what} preset {str(name_or_path)!r} (expected {names} or a "
                         "path to a .toml file)")
    return preset


def number_at(doc: Mapping[str, Any], path: Path, section: str | None, key: str, rng: Range,
              integer: bool = False) -> float:
    """The number ``[section] key`` of a parsed TOML file, checked against ``rng``."""
    where = f"{path}: [{section}] {key}" if section else f"{path}: {key}"
    table: Any = doc if section is None else doc.get(section)
    expected = f"{'an integer' if integer else 'a number'} in {rng}"
    if section is not None and not isinstance(table, Mapping):
        raise InputError(f"{path}: [{section}] missing or not a table (needs {key}: {expected})")
    if key not in table:
        raise InputError(f"{where}: missing, expected {expected}")
    v = table[key]
    ok_type = isinstance(v, int) if integer else isinstance(v, int | float)
    if isinstance(v, bool) or not ok_type:
        raise InputError(f"{where}: expected {expected}, got {type(v).__name__} {v!r}")
    if not rng.contains(float(v)):
        raise InputError(f"{where}: expected {expected}, got {v!r}")
    return v


def unknown_keys(doc: Mapping[str, Any], path: Path, known: Mapping[str, set[str]]) -> None:
    """Reject tables and keys the schema does not know (a typo must not pass silently).

    ``known`` maps a table name ("" for the top level) to its keys."""
    for name, value in doc.items():
        if isinstance(value, Mapping):
            if name not in known:
                raise InputError(f"{path}: unknown table [{name}]")
            extra = sorted(set(value) - known[name])
            if extra:
                raise InputError(f"{path}: [{name}] unknown keys {extra}")
        elif name not in known.get("", set()):
            raise InputError(f"{path}: unknown key {name!r}")


POSITIVE = Range(0.0, 1e9, lo_open=True)
NON_NEGATIVE = Range(0.0, 1e9)
ANY_FINITE = Range(-1e9, 1e9)

# Ranges of the flags that several command lines share (sil run, python -m ecu/plant).
SPEED_KMH = Range(5.0, 200.0, unit="km/h")
MU = Range(0.05, 1.5)
BUDGET_MS = Range(0.5, 10.0, unit="ms")  # at most the 10 ms period; the ECU step alone ~1 ms
DURATION_S = Range(0.0, 1e6, lo_open=True, unit="s")
SEED = Range(0.0, 2.0**63 - 1)  # numpy's generators take any integer >= 0


#: argparse type of a sensor-noise seed (an integer >= 0)
seed = ranged(SEED, integer=True)


def path_arg(text: str) -> Path:
    """An argparse ``type`` for a file or folder path: an empty one is refused (``Path("")``
    is the current folder, so ``--out ""`` would write a run's files beside the user's)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    return Path(text)


def check_output_file(path: Path) -> None:
    """An output file must be writable where it is asked for, checked before the run so a
    bad path is bad input (exit 2), not a traceback at the end of the run."""
    if not path.parent.is_dir():
        raise InputError(f"{path}: no such folder {path.parent}")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a file name")
    if not os.access(path.parent, os.W_OK | os.X_OK) or (path.exists()
                                                         and not os.access(path, os.W_OK)):
        raise InputError(f"{path}: cannot write")
