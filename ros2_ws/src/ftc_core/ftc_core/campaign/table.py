"""A campaign's result table: SQLite ``results.sqlite`` (table ``cases``) and ``results.csv``.

One row per case, the columns of ``ftc_core.campaign.columns``; only the process that runs the
campaign writes it (the workers return rows), each row as its case finishes.
"""
from __future__ import annotations

import csv
import os
import pathlib
import sqlite3
from collections.abc import Collection, Iterable, Mapping
from typing import Any, TextIO

import numpy as np

from ftc_core.campaign.columns import COLUMN_NAMES, COLUMNS
from ftc_core.campaign.spec import CampaignError

__all__ = ['ResultTable', 'read_csv']


class ResultTable:
    """The SQLite table ``cases`` of DIR/results.sqlite and its CSV copy DIR/results.csv.

    Only the process that runs the campaign writes it; every row is committed as its case
    finishes (and appended to the CSV), so an interrupted run keeps what finished.
    """

    SQLITE = 'results.sqlite'
    CSV = 'results.csv'

    def __init__(self, out_dir: str | os.PathLike[str], campaign_name: str | None = None) -> None:
        self.dir = pathlib.Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.dir / self.SQLITE)
        self.db.execute('PRAGMA journal_mode=WAL')
        cols = ', '.join(f'"{n}" {t}' + (' PRIMARY KEY' if n == 'case_id' else '')
                         for n, t in COLUMNS)
        self.db.execute(f'CREATE TABLE IF NOT EXISTS cases ({cols})')
        self.db.execute('CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)')
        have = [r[1] for r in self.db.execute('PRAGMA table_info(cases)')]
        if have != list(COLUMN_NAMES):
            raise CampaignError(f'{self.dir / self.SQLITE}: the table has other columns than '
                                'this version writes; use another --out directory')
        if campaign_name is not None:
            got = self.db.execute("SELECT value FROM meta WHERE key = 'campaign'").fetchone()
            if got is not None and got[0] != campaign_name:
                raise CampaignError(f'{self.dir}: holds the results of campaign {got[0]!r}, not '
                                    f'{campaign_name!r}; use another --out directory')
            self.db.execute("INSERT OR REPLACE INTO meta VALUES ('campaign', ?)",
                            (campaign_name,))
        self.db.commit()
        self._csv: TextIO | None = None

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()
            self._csv = None
        self.db.close()

    def __enter__(self) -> ResultTable:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def ids(self, statuses: Collection[str] | None = None) -> set[str]:
        """The case ids in the table (of the given statuses)."""
        if statuses is None:
            return {r[0] for r in self.db.execute('SELECT case_id FROM cases')}
        marks = ','.join('?' * len(statuses))
        return {r[0] for r in self.db.execute(
            f'SELECT case_id FROM cases WHERE status IN ({marks})', tuple(statuses))}

    def delete(self, ids: Iterable[str]) -> None:
        self.db.executemany('DELETE FROM cases WHERE case_id = ?', [(i,) for i in ids])
        self.db.commit()

    def insert(self, row: Mapping[str, Any]) -> None:
        values = [_sql_value(row.get(name)) for name in COLUMN_NAMES]
        self.db.execute(f'INSERT OR REPLACE INTO cases VALUES ({",".join("?" * len(values))})',
                        values)
        self.db.commit()
        if self._csv is None:
            self._csv = open(self.dir / self.CSV, 'a', newline='', encoding='utf-8')
        csv.writer(self._csv).writerow(_csv_value(v) for v in values)
        self._csv.flush()

    def rows(self, ids: Collection[str] | None = None) -> list[dict[str, Any]]:
        """Every row (dicts, in case order), or those of the ids given."""
        cur = self.db.execute('SELECT * FROM cases ORDER BY campaign, case_index, case_id')
        out = [dict(zip(COLUMN_NAMES, r)) for r in cur]
        return out if ids is None else [r for r in out if r['case_id'] in ids]

    def write_csv(self, ids: Collection[str] | None = None) -> pathlib.Path:
        """(Re)write the CSV from the SQLite table, in case order; returns its path."""
        if self._csv is not None:
            self._csv.close()
            self._csv = None
        path = self.dir / self.CSV
        with open(path, 'w', newline='', encoding='utf-8') as fh:
            writer = csv.writer(fh)
            writer.writerow(COLUMN_NAMES)
            for row in self.rows(ids):
                writer.writerow(_csv_value(row[n]) for n in COLUMN_NAMES)
        return path


def _sql_value(value: Any) -> Any:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


def _csv_value(value: Any) -> Any:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    return value


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The CSV table back as dicts with the SQLite types (None for an empty cell)."""
    types = dict(COLUMNS)
    out: list[dict[str, Any]] = []
    with open(path, newline='', encoding='utf-8') as fh:
        for rec in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for name in COLUMN_NAMES:
                text = rec[name]
                if text == '':
                    row[name] = None
                elif types[name] == 'INTEGER':
                    row[name] = int(text)
                elif types[name] == 'REAL':
                    row[name] = float(text)
                else:
                    row[name] = text
            out.append(row)
    return out
