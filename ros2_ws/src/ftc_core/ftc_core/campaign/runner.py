"""Running a campaign: batches of cases in a worker, on local processes or a Dask cluster.

The workers run `run_cases` on a list of plain dicts (`Case.payload()`), one batch, and return
a plain dict per case, its row; the offline simulator computes a batch's cases together
(``ftc_core.simulator.simulate_many``: the core over a batch axis, runs grouped by what they
must share). The calling process alone writes the table (``ftc_core.campaign.table``), each
batch's rows as the batch finishes, and shows the progress (``ftc_core.progress``: a bar with
the time left on a terminal, a line per 5 % or 30 s elsewhere). A case is still the unit of the
table and of resume: an interrupted batch leaves none of its rows, and the next run computes
those cases again.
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
                               needed_torques)
from ftc_core.campaign.columns import COLUMN_NAMES
from ftc_core.campaign.spec import Campaign, load_campaign
from ftc_core.campaign.table import ResultTable
from ftc_core.progress import Progress

if TYPE_CHECKING:  # pragma: no cover - typing only: the simulator is imported by the workers
    from ftc_core.capacity import NeededTorque
    from ftc_core.simulator import SimulationRecord

__all__ = ['run_case', 'run_cases', 'run_payloads', 'run_campaign', 'RunSummary', 'BATCH_SIZE']

# the progress bar: "<campaign>: 38%|###  | 3/8 cases [00:05<00:07, 0 diverged, 0 errors]"
_BAR_FORMAT = '{l_bar}{bar}| {n_fmt}/{total_fmt} cases [{elapsed}<{remaining}{postfix}]'
# The largest batch a worker gets: past a few hundred runs the per-case cost of a batched step
# no longer falls (docs/performance.md), and smaller batches keep the progress and the
# workers' balance fine.
BATCH_SIZE = 256


def _simulate(scenarios: Sequence[Mapping[str, Any]]) -> list[SimulationRecord | Exception]:
    """The offline simulator on resolved scenarios, one batch: the one call `run_cases` makes
    that a test can replace (tests/core/test_campaign.py interrupts a run there)."""
    from ftc_core.simulator import simulate_many
    return simulate_many(scenarios)


def run_case(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case (`Case.payload()`): its table row. See `run_cases`."""
    return run_cases([payload])[0]


def run_cases(payloads: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Run a batch of cases (`Case.payload()` each) together: their table rows (dicts of
    COLUMN_NAMES), in the same order. Never raises for a case itself: a diverged run and an
    exception are rows as well. The wall_time column of each is the batch's wall time shared
    out over its cases."""
    start = time.perf_counter()
    records = _simulate([p['scenario'] for p in payloads])
    torque = [p['inputs'].get('fault_kind') in TORQUE_KINDS for p in payloads]
    needed = iter(needed_torques([p['scenario'] for p, t in zip(payloads, torque) if t]))
    rows = [_row(p, rec, next(needed) if t else None)
            for p, rec, t in zip(payloads, records, torque)]
    share = (time.perf_counter() - start) / max(1, len(rows))
    finished = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='milliseconds')
    for row in rows:
        row.update(wall_time=share, finished_at=finished)
    return rows


def _row(payload: Mapping[str, Any], rec: SimulationRecord | Exception,
         needed: NeededTorque | Exception | None) -> dict[str, Any]:
    """The table row of one case from its record (or the exception that stopped it) and the
    torque its fault-free twin needed (None for a case without a torque fault)."""
    row: dict[str, Any] = {name: None for name in COLUMN_NAMES}
    row.update(payload['inputs'])
    row['worker'] = f'{socket.gethostname()}:{os.getpid()}'
    try:
        if isinstance(rec, Exception):
            raise rec
        _outcome(row, payload, rec, needed)
    except Exception as err:  # noqa: BLE001 - any failure of a case is a result
        row.update(status='error', diverged=0, error=_error_text(err))
    return row


def _outcome(row: dict[str, Any], payload: Mapping[str, Any], rec: SimulationRecord,
             needed: NeededTorque | Exception | None) -> None:
    """Fill `row` with the outcome and the metrics of the case's record."""
    m = metrics.compute(rec, settle=payload['settle'])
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
    inputs = payload['inputs']
    joint = inputs.get('fault_joint')
    if joint:
        row['e_rms_after_faulted'] = m['joints'][joint]['e_rms_after']
    row['e_rms_after_healthy'] = m['e_rms_after_healthy']
    mine = [f for f in m['faults'] if (f['kind'], f['joint'], f['onset']) ==
            (inputs.get('fault_kind'), joint, inputs.get('fault_onset'))]
    if mine:
        f = mine[0]
        row.update(fault_detection_delay=f['detection_delay'],
                   fault_isolated=_flag(f['isolated']), fault_class=f['fault_class'],
                   fault_class_correct=_flag(f['class_correct']),
                   classification_delay=f['classification_delay'],
                   reconfiguration_delay=f['reconfiguration_delay'])
    if needed is not None:
        row.update(_capacity(rec, rec.joint_names.index(joint), needed))


def _capacity(rec: SimulationRecord, joint: int,
              needed: NeededTorque | Exception) -> dict[str, Any]:
    """capacity_ratio and beyond_capacity of the campaign fault's joint (ftc_core.capacity,
    against the case's fault-free twin); none when that twin diverged (no needed torque)."""
    if isinstance(needed, FaultFreeDiverged):
        return {}
    if isinstance(needed, Exception):
        raise needed
    ratio = capacity_ratio(rec.faults, needed)[joint]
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


def _batches(payloads: Sequence[dict[str, Any]], size: int) -> list[list[dict[str, Any]]]:
    """`payloads` in batches of at most `size`, each of cases the simulator can run together
    (one `simulator.batch_key`; a group larger than `size` in near-equal parts), in case order
    within a batch."""
    from ftc_core.simulator import batch_key
    groups: dict[str, list[dict[str, Any]]] = {}
    for p in payloads:
        groups.setdefault(batch_key(p['scenario']), []).append(p)
    batches = []
    for members in groups.values():
        parts = math.ceil(len(members) / size)
        step = math.ceil(len(members) / parts)
        batches += [members[i:i + step] for i in range(0, len(members), step)]
    return batches


def _run_local(batches: Sequence[list[dict[str, Any]]], jobs: int,
               record: Callable[[list[dict[str, Any]]], None]) -> None:
    if jobs <= 1:
        for batch in batches:
            record(run_cases(batch))
        return
    ctx = multiprocessing.get_context('fork')
    pool = ctx.Pool(jobs, initializer=_ignore_sigint)
    try:
        for rows in pool.imap_unordered(run_cases, batches, chunksize=1):
            record(rows)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _run_dask(batches: Sequence[list[dict[str, Any]]], scheduler: Any,
              record: Callable[[list[dict[str, Any]]], None]) -> None:
    from distributed import Client, as_completed
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    futures = []
    try:
        futures = client.map(run_cases, batches, pure=False)
        by_key = {f.key: b for f, b in zip(futures, batches)}
        for future in as_completed(futures):
            try:
                rows = future.result()
            except Exception as err:  # noqa: BLE001 - e.g. a worker that died on this batch
                finished = datetime.datetime.now(datetime.timezone.utc).isoformat(
                    timespec='milliseconds')
                rows = []
                for payload in by_key[future.key]:
                    row: dict[str, Any] = {name: None for name in COLUMN_NAMES}
                    row.update(payload['inputs'], status='error', diverged=0,
                               error=f'on the cluster: {_error_text(err)}',
                               finished_at=finished)
                    rows.append(row)
            record(rows)
            future.release()
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        if client is not scheduler:
            client.close()


def _check_batch_size(batch_size: int | None) -> None:
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int)
                                   or batch_size < 1):
        raise ValueError(f'batch_size must be an integer >= 1, got {batch_size!r}')


def _execute(payloads: Sequence[dict[str, Any]], jobs: int | None, scheduler: Any,
             batch_size: int | None, record: Callable[[list[dict[str, Any]]], None]) -> None:
    """Run `payloads` in batches (at most `batch_size`; default: shared out evenly over the
    workers, at most BATCH_SIZE) on `jobs` local processes or the Dask `scheduler`, calling
    `record` with each batch's rows as it finishes."""
    if not payloads:
        return
    workers = 1 if scheduler is not None else jobs or os.cpu_count() or 1
    size = batch_size or max(1, min(BATCH_SIZE, math.ceil(len(payloads) / workers)))
    batches = _batches(payloads, size)
    if scheduler is not None:
        _run_dask(batches, scheduler, record)
    else:
        _run_local(batches, workers, record)


def run_payloads(payloads: Sequence[dict[str, Any]], jobs: int | None = None,
                 batch_size: int | None = None) -> list[dict[str, Any]]:
    """The rows of `payloads` (`Case.payload()` each, e.g. a reference's cases), in their order,
    run in batches on `jobs` local processes (default: the machine's cores), without a table."""
    _check_batch_size(batch_size)
    rows: dict[str, dict[str, Any]] = {}

    def record(done: list[dict[str, Any]]) -> None:
        for row in done:
            rows[row['case_id']] = row

    _execute(list(payloads), jobs, None, batch_size, record)
    return [rows[p['id']] for p in payloads]


def run_campaign(campaign: Campaign | str | pathlib.PurePath | Mapping[str, Any],
                 out_dir: str | os.PathLike[str], jobs: int | None = None, scheduler: Any = None,
                 progress: bool = True, limit: int | None = None, retry_errors: bool = False,
                 stream: TextIO | None = None, batch_size: int | None = None) -> RunSummary:
    """Run the cases of `campaign` (a Campaign or what load_campaign takes) that are not yet in
    the table of `out_dir`; returns a RunSummary (``interrupted`` after a KeyboardInterrupt,
    which is caught: the rows that finished are kept and a new call resumes).

    jobs: local worker processes (default: the machine's cores; 1 = in this process).
    scheduler: a Dask scheduler address or a distributed.Client (then `jobs` is not used).
    limit: run at most this many new cases (a partial run; the next call resumes).
    retry_errors: run again the cases recorded as errors.
    batch_size: the most cases a worker runs together (default: the cases shared out evenly
        over the workers, at most BATCH_SIZE); 1 runs them one by one.
    """
    _check_batch_size(batch_size)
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

    def record(rows: list[dict[str, Any]]) -> None:
        nonlocal ran
        for row in rows:
            table.insert(row)
            if row['status'] in statuses:
                statuses[row['status']] += 1
        ran += len(rows)
        bar.update(len(rows), note=f'{statuses["diverged"]} diverged, {statuses["error"]} errors')

    interrupted = False
    try:
        _execute([c.payload() for c in todo], jobs, scheduler, batch_size, record)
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
