"""A campaign's rows against a reference table of the same cases (docs/campaigns.md, "Reference").

A reference is a campaign's ``results.csv`` kept in the repository (a name ending in .gz is
gzipped), computed before the core was rewritten over a batch axis, so that the rewritten core
can show it computes the same campaign. Two are kept, the default preset's 324 cases:

* ``tests/core/data/campaign_default_reference.csv.gz``: as the preset runs them, with the
  2048-line encoders;
* ``tests/core/data/campaign_default_ideal_reference.csv.gz``: the same cases with ideal
  encoders (``encoder: ideal``; each row under its own case id).

The rule, per case (matched by case id), depends on the case's encoder, because a quantised
measurement makes the closed loop amplify a last-bit difference (a reordered sum, Pinocchio's
ABA in another frame convention: about 3e-13) into whole encoder counts within seconds, while
with ideal encoders it stays at 1e-16 (scripts/bench/bench_reference_sensitivity.py --growth):

* always: the same verdict (``status``: ok, diverged or error); a diverged case's
  ``divergence_time`` within one sample time (``dt``) of the reference's;
* a bounded case with ideal encoders, exact: every metric and outcome column equal, a REAL
  within ``REL_TOL`` relative (``ABS_TOL`` absolute near 0), an INTEGER or TEXT exactly;
* a bounded case with quantised encoders, at the encoders' scale: every INTEGER and TEXT
  column exactly (the saturation counts, the fault's class, whether it was isolated), the
  event delays (``*_delay``) within ``DELAY_TOL`` s, every other REAL within
  ``ENCODER_REL_TOL`` relative (``ENCODER_ABS_TOL`` absolute near 0). Measured: with only the
  ABA's convention changed (LOCAL to WORLD), all 324 cases keep their verdict and every INTEGER
  and TEXT column, one divergence moves by one step, the REAL columns differ by up to 4.1e-2
  relative (the torque peaks; the errors' RMS by up to 2e-3) and one classification delay by
  0.21 s (docs/campaigns.md).

The timing columns (``OUTCOME_TIMING``), the ``scenario`` text (the inputs, which the case id
already stands for) and ``case_index`` (the case's place in its campaign, which grows) are not
compared, nor columns the reference does not have (added after it
was made). A reference row holds its case's resolved scenario, so `payload` runs it again even
after the campaign preset has changed.
"""
from __future__ import annotations

import csv
import gzip
import io
import json
import math
import os
from collections.abc import Mapping
from typing import IO, Any

from ftc_core.campaign.columns import COLUMNS, INPUT_COLUMNS, OUTCOME_TIMING

__all__ = ['REL_TOL', 'ABS_TOL', 'ENCODER_REL_TOL', 'ENCODER_ABS_TOL', 'DELAY_TOL',
           'read_reference', 'write_reference', 'payload', 'differences']

REL_TOL = 1e-9           # ideal encoders: Pinocchio's batched and single calls differ by 1e-12
ABS_TOL = 1e-12
ENCODER_REL_TOL = 0.1    # quantised encoders: 2.5x the largest difference measured (4.1e-2)
ENCODER_ABS_TOL = 1e-5   # rad, N m: about 1.5 counts of the 2048-line encoders (6.4e-6 rad)
DELAY_TOL = 0.5          # s: 2.3x the largest measured shift of a decision (0.21 s)
_TYPES = dict(COLUMNS)
_SKIP = {*OUTCOME_TIMING, 'scenario', 'case_index'}


def _parse(name: str, text: str) -> Any:
    if text == '':
        return None
    kind = _TYPES.get(name, 'TEXT')
    return int(text) if kind == 'INTEGER' else float(text) if kind == 'REAL' else text


def _open(path: str | os.PathLike[str], mode: str) -> IO[str]:
    """Text file `path` for 'r' or 'w'; gzipped if its name ends in .gz (written with mtime 0,
    so the same table gives the same bytes)."""
    if not os.fspath(path).endswith('.gz'):
        return open(path, mode, newline='', encoding='utf-8')
    return io.TextIOWrapper(gzip.GzipFile(path, mode + 'b', mtime=0), encoding='utf-8',
                            newline='')


def read_reference(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """The reference rows by case id, each with the columns the file has (typed as COLUMNS).
    ValueError (a missing column or a bad number), OSError or EOFError for a file that is not
    one."""
    with _open(path, 'r') as fh:
        reader = csv.DictReader(fh)
        missing = {'case_id', 'status', 'dt', 'scenario'} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f'no column {", ".join(sorted(missing))}')
        return {rec['case_id']: {k: _parse(k, v) for k, v in rec.items()} for rec in reader}


def write_reference(rows: list[Mapping[str, Any]], path: str | os.PathLike[str]) -> None:
    """Write campaign rows (``ResultTable.rows()``, in case order) as a reference: every
    column but the timing ones, floats as repr (exact)."""
    names = [name for name, _ in COLUMNS if name not in OUTCOME_TIMING]
    with _open(path, 'w') as fh:
        writer = csv.writer(fh, lineterminator='\n')
        writer.writerow(names)
        for row in rows:
            writer.writerow('' if row[n] is None else repr(row[n]) if isinstance(row[n], float)
                            else row[n] for n in names)


def payload(reference: Mapping[str, Any]) -> dict[str, Any]:
    """The worker payload (`Case.payload`, for `run_case`) of a reference row."""
    return {'id': reference['case_id'],
            'inputs': {name: reference[name] for name, _ in INPUT_COLUMNS if name in reference},
            'scenario': json.loads(reference['scenario']), 'settle': reference['settle']}


def _close(name: str, want: Any, got: Any, quantised: bool) -> bool:
    if want is None or got is None:
        return want is None and got is None
    if isinstance(want, float) or isinstance(got, float):
        if math.isnan(want) or math.isnan(got):
            return math.isnan(want) and math.isnan(got)
        if not quantised:
            return math.isclose(want, got, rel_tol=REL_TOL, abs_tol=ABS_TOL)
        if name.endswith('_delay'):
            return abs(got - want) <= DELAY_TOL
        return math.isclose(want, got, rel_tol=ENCODER_REL_TOL, abs_tol=ENCODER_ABS_TOL)
    return bool(want == got)


def differences(reference: Mapping[str, Any], row: Mapping[str, Any]) -> list[str]:
    """What in `row` breaks the rule against its `reference` row (module docstring); [] if
    nothing. Each entry names the column and both values."""
    if reference['status'] != row['status']:
        return [f'status: {row["status"]} (reference {reference["status"]})']
    if row['status'] == 'diverged':
        want, got = reference['divergence_time'], row['divergence_time']
        if want is None or got is None or abs(got - want) > row['dt'] * (1 + 1e-9):
            return [f'divergence_time: {got} s (reference {want} s, within one step '
                    f'{row["dt"]} s)']
        return []
    quantised = reference.get('encoder') != 'ideal'
    out = []
    for name, want in reference.items():
        if name in _SKIP or name not in row:
            continue
        got = row[name]
        if not _close(name, want, got, quantised):
            out.append(f'{name}: {got!r} (reference {want!r})')
    return out
