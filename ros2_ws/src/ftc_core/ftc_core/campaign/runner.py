"""Running a campaign: one case in a worker, the cases on local processes or a Dask cluster.

The workers run `run_case` on a plain dict (`Case.payload()`) and return a plain dict, the
row; the calling process alone writes the table (``ftc_core.campaign.table``), each row as its
case finishes, and shows the progress (``ftc_core.progress``: a bar with the time left on a
terminal, a line per 5 % or 30 s elsewhere).
"""
from __future__ import annotations

import datetime
import math
import multiprocessing
import os
import pathlib
import signal
import socket
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TextIO

from ftc_core import metrics
from ftc_core.capacity import (TORQUE_KINDS, FaultFreeDiverged, beyond_capacity, capacity_ratio,
                               needed_torque)
from ftc_core.campaign.columns import COLUMN_NAMES
from ftc_core.campaign.spec import Campaign, load_campaign
from ftc_core.campaign.table import ResultTable
from ftc_core.progress import Progress

if TYPE_CHECKING:  # pragma: no cover - typing only: the simulator is imported by the workers
    from ftc_core.simulator import SimulationRecord

__all__ = ['run_case', 'run_campaign', 'RunSummary']

# the progress bar: "<campaign>: 38%|###  | 3/8 cases [00:05<00:07, 0 diverged, 0 errors]"
_BAR_FORMAT = '{l_bar}{bar}| {n_fmt}/{total_fmt} cases [{elapsed}<{remaining}{postfix}]'


def _simulate(scenario: Mapping[str, Any]) -> SimulationRecord:
    """The offline simulator on one resolved scenario: the one call `run_case` makes that a
    test can replace (tests/core/test_campaign.py interrupts a run there)."""
    from ftc_core.simulator import simulate
    return simulate(scenario)


def run_case(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case (`Case.payload()`): returns its table row (a dict of COLUMN_NAMES). Never
    raises for the case itself: a diverged run and an exception are rows as well."""
    row: dict[str, Any] = {name: None for name in COLUMN_NAMES}
    row.update(payload['inputs'])
    row['worker'] = f'{socket.gethostname()}:{os.getpid()}'
    start = time.perf_counter()
    try:
        rec = _simulate(payload['scenario'])
        m = metrics.compute(rec, settle=payload['settle'])
    except Exception as err:  # noqa: BLE001 - any failure of a case is a result
        row.update(status='error', diverged=0, error=_error_text(err))
    else:
        row.update(status='diverged' if rec.diverged else 'ok', diverged=int(rec.diverged),
                   divergence_time=rec.divergence_time,
                   divergence_reason=rec.divergence_reason or None, steps=int(rec.t.size),
                   steps_planned=rec.steps_planned, isolated_joint=m['isolated_joint'])
        for j, joint in enumerate(rec.joint_names):
            row[f'saturation_count_{joint}'] = rec.saturation_count[j]
            row[f'position_limit_hit_{joint}'] = int(rec.position_limit_hit[j])
            for key, value in m['joints'][joint].items():
                row[f'{key}_{joint}'] = int(value) if isinstance(value, bool) else value
        after = [m['joints'][j]['e_rms_after'] for j in rec.joint_names]
        peaks = [m['joints'][j]['e_max_after'] for j in rec.joint_names]
        if all(v is not None for v in after):
            row['e_rms_after_all'] = math.sqrt(sum(v * v for v in after) / len(after))
            row['e_max_after_all'] = max(peaks)
        joint = payload['inputs'].get('fault_joint')
        if joint:
            row['e_rms_after_faulted'] = m['joints'][joint]['e_rms_after']
        row['e_rms_after_healthy'] = m['e_rms_after_healthy']
        inputs = payload['inputs']
        mine = [f for f in m['faults'] if (f['kind'], f['joint'], f['onset']) ==
                (inputs.get('fault_kind'), joint, inputs.get('fault_onset'))]
        if mine:
            f = mine[0]
            row.update(fault_detection_delay=f['detection_delay'],
                       fault_isolated=_flag(f['isolated']), fault_class=f['fault_class'],
                       fault_class_correct=_flag(f['class_correct']),
                       classification_delay=f['classification_delay'],
                       reconfiguration_delay=f['reconfiguration_delay'])
        if inputs.get('fault_kind') in TORQUE_KINDS:
            row.update(_capacity(payload['scenario'], rec, rec.joint_names.index(joint)))
    row['wall_time'] = time.perf_counter() - start
    row['finished_at'] = datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec='milliseconds')
    return row


def _capacity(scenario: Mapping[str, Any], rec: SimulationRecord, joint: int) -> dict[str, Any]:
    """capacity_ratio and beyond_capacity of the campaign fault's joint (ftc_core.capacity,
    against the case's fault-free twin); None when that twin diverges (no needed torque)."""
    try:
        ratio = capacity_ratio(rec.faults, needed_torque(scenario))[joint]
    except FaultFreeDiverged:
        return {}
    return {'capacity_ratio': ratio, 'beyond_capacity': _flag(beyond_capacity([ratio])[0])}


def _flag(value: bool | None) -> int | None:
    return None if value is None else int(value)


def _error_text(err: BaseException) -> str:
    frames = traceback.extract_tb(err.__traceback__)
    where = f' (at {pathlib.Path(frames[-1].filename).name}:{frames[-1].lineno})' if frames else ''
    text = ' '.join(str(err).split())
    return f'{type(err).__name__}: {text}{where}'


@dataclass
class RunSummary:
    """What one call of `run_campaign` did."""

    total: int                # cases of the campaign
    skipped: int              # already in the table
    ran: int                  # finished in this call
    interrupted: bool
    wall_time: float          # s
    table: ResultTable | None = None
    rows: list[dict[str, Any]] = field(default_factory=list)   # the campaign's rows, in case order


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_local(payloads: Sequence[dict[str, Any]], jobs: int, record: Callable[[dict[str, Any]], None]) -> None:
    if jobs <= 1:
        for p in payloads:
            record(run_case(p))
        return
    ctx = multiprocessing.get_context('fork')
    pool = ctx.Pool(jobs, initializer=_ignore_sigint)
    try:
        for row in pool.imap_unordered(run_case, payloads, chunksize=1):
            record(row)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _run_dask(payloads: Sequence[dict[str, Any]], scheduler: Any, record: Callable[[dict[str, Any]], None]) -> None:
    from distributed import Client, as_completed
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    futures = []
    try:
        futures = client.map(run_case, payloads, pure=False)
        by_key = {f.key: p for f, p in zip(futures, payloads)}
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as err:  # noqa: BLE001 - e.g. a worker that died on this case
                payload = by_key[future.key]
                row = {name: None for name in COLUMN_NAMES}
                row.update(payload['inputs'], status='error', diverged=0,
                           error=f'on the cluster: {_error_text(err)}',
                           finished_at=datetime.datetime.now(datetime.timezone.utc).isoformat(
                               timespec='milliseconds'))
            record(row)
            future.release()
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        if client is not scheduler:
            client.close()


def run_campaign(campaign: Campaign | str | pathlib.PurePath | Mapping[str, Any],
                 out_dir: str | os.PathLike[str], jobs: int | None = None, scheduler: Any = None,
                 progress: bool = True, limit: int | None = None, retry_errors: bool = False,
                 stream: TextIO | None = None) -> RunSummary:
    """Run the cases of `campaign` (a Campaign or what load_campaign takes) that are not yet in
    the table of `out_dir`; returns a RunSummary (``interrupted`` after a KeyboardInterrupt,
    which is caught: the rows that finished are kept and a new call resumes).

    jobs: local worker processes (default: the machine's cores; 1 = in this process).
    scheduler: a Dask scheduler address or a distributed.Client (then `jobs` is not used).
    limit: run at most this many new cases (a partial run; the next call resumes).
    retry_errors: run again the cases recorded as errors.
    """
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    start = time.monotonic()
    table = ResultTable(out_dir, campaign.name)
    if retry_errors:
        errors = table.ids(['error']) & {c.id for c in campaign.cases}
        table.delete(errors)
    table.write_csv()                       # the CSV starts equal to the table
    done = table.ids()
    todo = [c for c in campaign.cases if c.id not in done]
    if limit is not None:
        todo = todo[:max(0, int(limit))]
    bar = Progress(len(todo), desc=campaign.name, unit='case', stream=stream, enabled=progress,
                   bar_format=_BAR_FORMAT, line_count=20, line_period=30.0)
    ran, statuses = 0, {'diverged': 0, 'error': 0}

    def record(row: dict[str, Any]) -> None:
        nonlocal ran
        table.insert(row)
        ran += 1
        if row['status'] in statuses:
            statuses[row['status']] += 1
        bar.update(1, note=f'{statuses["diverged"]} diverged, {statuses["error"]} errors')

    interrupted = False
    payloads = [c.payload() for c in todo]
    try:
        if not payloads:
            pass
        elif scheduler is not None:
            _run_dask(payloads, scheduler, record)
        else:
            _run_local(payloads, jobs or os.cpu_count() or 1, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    ids = {c.id for c in campaign.cases}
    table.write_csv()
    rows = table.rows(ids)
    return RunSummary(total=len(campaign.cases), skipped=len(ids & done), ran=ran,
                      interrupted=interrupted, wall_time=time.monotonic() - start, table=table,
                      rows=rows)
