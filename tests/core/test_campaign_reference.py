"""The default campaign against its reference table (ftc_core.campaign.reference): the rule
itself, and a sample of the reference's cases run again with today's core, which must agree
(the whole table: scripts/check_campaign_reference.py, docs/campaigns.md "Reference")."""
import itertools
import pathlib

import pytest

from ftc_core.campaign import run_case
from ftc_core.campaign.reference import REL_TOL, differences, payload, read_reference

REFERENCE = pathlib.Path(__file__).parent / 'data' / 'campaign_default_reference.csv.gz'
LAWS = ('pftc_smc', 'aftc_smc', 'aftc_ssmc')


@pytest.fixture(scope='module')
def reference():
    return read_reference(REFERENCE)


def sample(reference):
    """One case per fault kind and verdict (ok, diverged), the laws taken in turn."""
    rows = sorted(reference.values(), key=lambda r: r['case_index'])
    kinds = sorted({r['fault_kind'] for r in rows})
    picked = []
    for i, (kind, status) in enumerate(itertools.product(kinds, ('ok', 'diverged'))):
        match = [r for r in rows if r['fault_kind'] == kind and r['status'] == status]
        if match:
            law = LAWS[i % len(LAWS)]
            picked.append(next((r for r in match if r['controller'] == law), match[0]))
    return picked


def test_the_reference_is_the_default_campaign_with_both_verdicts(reference):
    rows = list(reference.values())
    assert {r['campaign'] for r in rows} == {'default'}
    assert {r['status'] for r in rows} == {'ok', 'diverged'}
    assert {r['fault_kind'] for r in rows} == {'bias', 'loss_of_effectiveness', 'lock_in_place',
                                              'total_failure'}


def test_the_rule_flags_a_changed_verdict_metric_or_divergence_time(reference):
    ok = next(r for r in reference.values() if r['status'] == 'ok')
    assert differences(ok, dict(ok)) == []
    key = next(k for k, v in ok.items() if k.startswith('e_rms_after_') and isinstance(v, float))
    assert differences(ok, dict(ok, **{key: ok[key] * (1 + REL_TOL / 10)})) == []
    assert [d.split(':')[0] for d in differences(ok, dict(ok, **{key: ok[key] * (1 + 1e-7)}))
            ] == [key]
    assert differences(ok, dict(ok, status='diverged'))[0].startswith('status')
    gone = next(r for r in reference.values() if r['status'] == 'diverged')
    dt = gone['dt']
    assert differences(gone, dict(gone, divergence_time=gone['divergence_time'] + dt)) == []
    assert differences(gone, dict(gone, divergence_time=gone['divergence_time'] + 2 * dt))


@pytest.mark.parametrize('row', sample(read_reference(REFERENCE)),
                         ids=lambda r: f'{r["fault_kind"]}-{r["status"]}-{r["controller"]}')
def test_a_reference_case_run_again_agrees(row):
    assert differences(row, run_case(payload(row))) == []
