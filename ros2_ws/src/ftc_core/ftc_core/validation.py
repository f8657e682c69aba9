"""Checks of user input (scenario files, campaign files, gain presets) and their errors.

One error hierarchy: :class:`InputError` is the base of every error raised for bad input by
these checks; ``ScenarioError``, ``CampaignError``, ``GainError`` and ``FaultSpecError`` (a
fault specification, ``ftc_core.faults``) derive from it, so a caller
can catch all of them at once or each kind alone. Every message names where the input comes
from, the key (or field) and the condition it violates.

Two styles of message, each kept from the parser that uses it:

* :class:`Checks`, for files of keys: ``<source>: <key>: <condition>, got <value>``;
* :func:`per_joint` and :func:`require_per_joint`, for per-joint gains:
  ``<where>[joint <j>] = <value>: violates <condition>``.
"""
from __future__ import annotations

import math
import pathlib
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike
import yaml

__all__ = ['InputError', 'Checks', 'read_yaml_input', 'preset_names', 'per_joint',
           'require_per_joint']

_WORD = re.compile(r'^[A-Za-z0-9_-]+$')


class InputError(ValueError):
    """Input that cannot be used; the message names where, the key and the condition."""


class Checks:
    """The checks of one input: each raises `error` (an InputError subclass) with a message
    ``<source>: <key>: <condition>``."""

    def __init__(self, error: type[InputError], source: str) -> None:
        self.error, self.source = error, source

    def fail(self, key: str, message: str) -> NoReturn:
        raise self.error(f'{self.source}: {key}: {message}')

    def number(self, value: Any, key: str, low: float | None = None, low_open: bool = False,
               integer: bool = False) -> float | int:
        """A finite number (a bool is not one), >= low (> low with low_open); an int if
        `integer`, else a float."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f'must be a number, got {value!r}')
        if integer and not isinstance(value, int):
            self.fail(key, f'must be an integer, got {value!r}')
        if not math.isfinite(value):
            self.fail(key, f'must be finite, got {value!r}')
        if low is not None and (value <= low if low_open else value < low):
            self.fail(key, f'must be {">" if low_open else ">="} {low}, got {value!r}')
        return value if integer else float(value)

    def text(self, value: Any, key: str) -> str:
        """A non-empty string, stripped."""
        if not isinstance(value, str) or not value.strip():
            self.fail(key, f'must be a non-empty string, got {value!r}')
        return value.strip()

    def word(self, value: Any, key: str) -> str:
        """A name: one or more letters, digits, _ and -."""
        if not isinstance(value, str) or not _WORD.match(value):
            self.fail(key, f'must be a word of letters, digits, _ and -, got {value!r}')
        return value

    def flag(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f'must be true or false, got {value!r}')
        return value

    def mapping(self, value: Any, key: str, allowed: Sequence[str]) -> dict:
        """A mapping whose keys are all in `allowed`, as a dict."""
        if not isinstance(value, Mapping):
            self.fail(key, f'must be a mapping with keys from {", ".join(allowed)}, '
                           f'got {value!r}')
        self.known_keys(value, key, allowed)
        return dict(value)

    def known_keys(self, value: Mapping, key: str, allowed: Sequence[str]) -> None:
        unknown = sorted(map(str, set(value) - set(allowed)))
        if unknown:
            self.fail(key, f'unknown key(s) {", ".join(unknown)}; valid: {", ".join(allowed)}')

    def vector(self, value: Any, key: str, n: int = 3) -> np.ndarray:
        """A list of exactly n finite numbers (one per joint)."""
        if not isinstance(value, (list, tuple)) or len(value) != n:
            self.fail(key, f'must be a list of {n} numbers (one per joint), got {value!r}')
        return np.array([self.number(v, f'{key}[{i}]') for i, v in enumerate(value)])

    def choices(self, values: Sequence, valid: Iterable, key: str) -> None:
        """Every value one of `valid`, none twice."""
        valid = tuple(valid)
        for v in values:
            if v not in valid:
                self.fail(key, f'unknown value {v!r}; valid: {", ".join(map(str, valid))}')
        if len(set(map(str, values))) != len(values):
            self.fail(key, f'a value is listed twice: {values}')


def preset_names(folder: pathlib.Path) -> list[str]:
    """The names of the preset files ``<folder>/<name>.yaml``, sorted."""
    return sorted(p.stem for p in folder.glob('*.yaml'))


def read_yaml_input(source: str | pathlib.PurePath, folder: pathlib.Path, what: str,
                    error: type[InputError]) -> tuple[object, pathlib.Path]:
    """(document, path) of a YAML input: the file `source`, or, for a name without a suffix
    that is no file, the preset ``<folder>/<source>.yaml``. Raises `error` for an unknown
    preset (naming the presets), a file that cannot be read and invalid YAML."""
    path = pathlib.Path(source)
    if not path.suffix and not path.exists():
        path = folder / f'{source}.yaml'
        if not path.exists():
            raise error(f'no {what} {str(source)!r}: neither a file nor a preset; presets: '
                        f'{", ".join(preset_names(folder))}')
    try:
        return yaml.safe_load(path.read_text(encoding='utf-8')), path
    except OSError as err:
        raise error(f'{path}: cannot read: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise error(f'{path}: not valid YAML: {err}') from None


def per_joint(value: ArrayLike, n: int, where: str, error: type[InputError]) -> tuple[float, ...]:
    """A scalar (the same for every joint) or n finite numbers, as a tuple of n floats."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f'{where} = {value!r}: not a number or list of numbers') from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise error(f'{where} = {value!r}: need a scalar or {n} values (one per joint)')
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise error(f'{where}[joint {bad[0] + 1}] = {arr[bad[0]]}: not finite')
    return tuple(float(x) for x in arr)


def require_per_joint(values: Sequence[float], ok: Callable[[np.ndarray], np.ndarray],
                      where: str, condition: str, error: type[InputError]) -> None:
    """Raise `error` naming the first joint whose value fails `ok` (elementwise) and
    `condition`."""
    bad = np.flatnonzero(~ok(np.asarray(values)))
    if bad.size:
        j = bad[0]
        raise error(f'{where}[joint {j + 1}] = {values[j]}: violates {condition}')
