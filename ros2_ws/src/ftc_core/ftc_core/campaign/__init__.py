"""Fault campaigns: many faults, many controllers, one table (no ROS here).

A campaign file (its format: ``spec``; presets ``ftc_core/campaigns/*.yaml``; docs/campaigns.md)
spans a grid, or a seeded random sample, over the fault, the plant's model error, the controller
and the gain preset, on top of a base scenario (docs/scenarios.md). Every case is one resolved
scenario (one fault set, one law), run by the offline simulator in batches of cases
(``ftc_core.simulator.simulate_many``) and scored with ``ftc_core.metrics.compute``; the results go into one table, one row per case.

The package, one module per concern:

* ``spec``: the campaign file, its validation and its cases (``load_campaign``, ``Case``, ids);
* ``sampling``: the grid and the seeded random draws of the axes;
* ``columns``: the table's columns (per joint: the robot model's joint names);
* ``runner``: a batch of cases in a worker, local processes or Dask, resume, progress;
* ``table``: the SQLite table and its CSV copy;
* ``report``: the Markdown summary;
* ``figures``: the PNG figures.

Case id: the first 12 hex digits of the SHA-256 of the case's resolved scenario (the mapping
``case_scenario`` returns, without name, description and paper) and the settle time, as
canonical JSON; the same inputs give the same id in any campaign, order or run.

The table (SQLite ``results.sqlite``, table ``cases``, and ``results.csv``, same columns): one
row per case, the columns of ``COLUMNS`` (input columns, outcome columns, the metrics of
``metrics.compute`` flattened as ``<key>_<joint>`` and three summaries over the joints). A run
skips the cases already in the table, writes each row as its case finishes, records a diverged
run as ``status = diverged`` with its ``divergence_time``, and an exception as ``status = error``
with its ``error``; it never stops for one case. See docs/campaigns.md for the columns.

Execution: local worker processes (multiprocessing, ``jobs``) or a Dask distributed cluster
(``scheduler``: its address, or a ``distributed.Client``); the workers run ``run_cases`` on a
list of plain dicts (a batch) and return a plain dict per case, the calling process alone writes
the table.
"""
from ftc_core.campaign.columns import COLUMN_NAMES, COLUMNS, OUTCOME_TIMING
from ftc_core.campaign.figures import make_figures, reconfiguration_figure
from ftc_core.campaign.report import summary_markdown
from ftc_core.campaign.runner import RunSummary, run_campaign, run_case
from ftc_core.campaign.spec import (CAMPAIGN_DIR, Campaign, CampaignError, Case, campaign_names,
                                    case_id, case_scenario, export_case, load_campaign)
from ftc_core.campaign.table import ResultTable, read_csv

__all__ = ['Campaign', 'CampaignError', 'Case', 'ResultTable', 'RunSummary', 'COLUMNS',
           'COLUMN_NAMES', 'CAMPAIGN_DIR', 'load_campaign', 'campaign_names', 'case_id',
           'case_scenario', 'run_case', 'run_campaign', 'export_case', 'summary_markdown',
           'make_figures', 'reconfiguration_figure', 'read_csv', 'OUTCOME_TIMING']
