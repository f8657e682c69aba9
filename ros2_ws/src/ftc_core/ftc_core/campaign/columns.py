"""The columns of a campaign's result table: one row per case (docs/campaigns.md).

Input columns (what a case is), outcome columns (how its run ended), the metrics of
``ftc_core.metrics.compute`` flattened as ``<key>_<joint>`` and summaries over the joints. The
per-joint columns are named by the robot model's joints (the URDF, ``ftc_core.robot_model``), the
same names the simulator's run records and the graph's messages carry.
"""
from __future__ import annotations

from collections.abc import Sequence

from ftc_core import metrics
from ftc_core.robot_model import load_robot

__all__ = ['JOINTS', 'NO_FAULT', 'INPUT_COLUMNS', 'OUTCOME_COLUMNS', 'METRIC_COLUMNS',
           'SUMMARY_COLUMNS', 'COLUMNS', 'COLUMN_NAMES', 'OUTCOME_TIMING']

JOINTS: tuple[str, ...] = load_robot().joint_names
NO_FAULT = 'none'      # the fault_kind of a case without a campaign fault (a baseline)


def _metric_columns(joints: Sequence[str]) -> list[tuple[str, str]]:
    cols: list[tuple[str, str]] = []
    for key, _label, _unit in metrics.ROWS:
        kind = 'INTEGER' if key == 'false_alarm' else 'REAL'
        cols += [(f'{key}_{joint}', kind) for joint in joints]
    return cols


INPUT_COLUMNS = (
    ('case_id', 'TEXT'), ('case_index', 'INTEGER'), ('campaign', 'TEXT'), ('base', 'TEXT'),
    ('controller', 'TEXT'), ('gains', 'TEXT'), ('fault_kind', 'TEXT'), ('fault_joint', 'TEXT'),
    ('fault_magnitude', 'REAL'), ('fault_profile', 'TEXT'), ('fault_onset', 'REAL'),
    ('fault_duration', 'REAL'), ('extra_faults', 'INTEGER'), ('payload_mass', 'REAL'),
    ('mass_scale', 'REAL'), ('friction_scale', 'REAL'), ('reconfiguration', 'INTEGER'),
    ('dt', 'REAL'), ('duration', 'REAL'),
    ('encoder', 'TEXT'), ('substeps', 'INTEGER'), ('divergence_bound', 'REAL'),
    ('settle', 'REAL'), ('scenario', 'TEXT'))
OUTCOME_COLUMNS = (
    ('status', 'TEXT'), ('diverged', 'INTEGER'), ('divergence_time', 'REAL'),
    ('divergence_reason', 'TEXT'), ('error', 'TEXT'), ('steps', 'INTEGER'),
    ('steps_planned', 'INTEGER'),
    *((f'saturation_count_{j}', 'INTEGER') for j in JOINTS),
    *((f'position_limit_hit_{j}', 'INTEGER') for j in JOINTS),
    ('isolated_joint', 'TEXT'), ('wall_time', 'REAL'), ('finished_at', 'TEXT'),
    ('worker', 'TEXT'))
SUMMARY_COLUMNS = (('e_rms_after_all', 'REAL'), ('e_max_after_all', 'REAL'),
                   ('e_rms_after_faulted', 'REAL'), ('e_rms_after_healthy', 'REAL'),
                   ('fault_detection_delay', 'REAL'), ('fault_isolated', 'INTEGER'),
                   ('fault_class', 'TEXT'), ('fault_class_correct', 'INTEGER'),
                   ('classification_delay', 'REAL'), ('reconfiguration_delay', 'REAL'),
                   ('capacity_ratio', 'REAL'), ('beyond_capacity', 'INTEGER'))
METRIC_COLUMNS = tuple(_metric_columns(JOINTS))
COLUMNS = INPUT_COLUMNS + OUTCOME_COLUMNS + METRIC_COLUMNS + SUMMARY_COLUMNS
COLUMN_NAMES = tuple(name for name, _ in COLUMNS)
# columns that depend on when and where a case ran, not on its inputs
OUTCOME_TIMING = ('wall_time', 'finished_at', 'worker')
