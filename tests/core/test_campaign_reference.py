"""The default campaign against its reference tables (ftc_core.campaign.reference): the rule
itself, and a sample of each reference's cases run again with today's core as one batch, which
must agree (the whole tables: scripts/check_campaign_reference.py, docs/campaigns.md
"Reference")."""
import itertools
import pathlib

import pytest

from ftc_core.campaign.reference import (DELAY_TOL, ENCODER_REL_TOL, REL_TOL, differences,
                                         payload, read_reference)
from ftc_core.campaign.runner import run_cases

DATA = pathlib.Path(__file__).parent / 'data'
REFERENCES = {'encoders': DATA / 'campaign_default_reference.csv.gz',
              'ideal': DATA / 'campaign_default_ideal_reference.csv.gz'}
LAWS = ('pftc_smc', 'aftc_smc', 'aftc_ssmc')


@pytest.fixture(scope='module')
def reference():
    return read_reference(REFERENCES['encoders'])


@pytest.fixture(scope='module')
def ideal():
    return read_reference(REFERENCES['ideal'])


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


def test_the_ideal_reference_is_the_same_cases_with_ideal_encoders(reference, ideal):
    assert len(ideal) == len(reference)
    assert {r['encoder'] for r in ideal.values()} == {'ideal'}
    assert 'ideal' not in {r['encoder'] for r in reference.values()}
    pairs = {r['case_index']: r for r in reference.values()}
    for r in ideal.values():
        twin = pairs[r['case_index']]
        assert (r['controller'], r['fault_kind'], r['fault_joint'], r['fault_magnitude']) == (
            twin['controller'], twin['fault_kind'], twin['fault_joint'], twin['fault_magnitude'])


def _metric(row):
    return next(k for k, v in row.items() if k.startswith('e_rms_after_') and isinstance(v, float))


def test_the_exact_rule_flags_a_changed_verdict_metric_or_divergence_time(ideal):
    ok = next(r for r in ideal.values() if r['status'] == 'ok')
    assert differences(ok, dict(ok)) == []
    key = _metric(ok)
    assert differences(ok, dict(ok, **{key: ok[key] * (1 + REL_TOL / 10)})) == []
    assert [d.split(':')[0] for d in differences(ok, dict(ok, **{key: ok[key] * (1 + 1e-7)}))
            ] == [key]
    assert differences(ok, dict(ok, status='diverged'))[0].startswith('status')
    gone = next(r for r in ideal.values() if r['status'] == 'diverged')
    dt = gone['dt']
    assert differences(gone, dict(gone, divergence_time=gone['divergence_time'] + dt)) == []
    assert differences(gone, dict(gone, divergence_time=gone['divergence_time'] + 2 * dt))


def test_the_encoder_rule_holds_metrics_at_the_encoders_scale_and_counts_exactly(reference):
    ok = next(r for r in reference.values() if r['status'] == 'ok'
              and r['classification_delay'] is not None)
    key = _metric(ok)
    assert differences(ok, dict(ok, **{key: ok[key] * (1 + ENCODER_REL_TOL / 2)})) == []
    assert [d.split(':')[0] for d in differences(
        ok, dict(ok, **{key: ok[key] * (1 + 2 * ENCODER_REL_TOL)}))] == [key]
    late = ok['classification_delay'] + DELAY_TOL / 2
    assert differences(ok, dict(ok, classification_delay=late)) == []
    assert differences(ok, dict(ok, classification_delay=late + DELAY_TOL))
    count = 'saturation_count_joint_1'
    assert [d.split(':')[0] for d in differences(ok, dict(ok, **{count: ok[count] + 1}))
            ] == [count]
    assert differences(ok, dict(ok, fault_class='none' if ok['fault_class'] != 'none'
                                else 'stuck'))
    gone = next(r for r in reference.values() if r['status'] == 'diverged')
    dt = gone['dt']
    assert differences(gone, dict(gone, divergence_time=gone['divergence_time'] + dt)) == []
    assert differences(gone, dict(gone, divergence_time=gone['divergence_time'] + 2 * dt))


@pytest.mark.parametrize('name', sorted(REFERENCES))
def test_a_batch_of_reference_cases_run_again_agrees(name):
    rows = sample(read_reference(REFERENCES[name]))
    got = run_cases([payload(r) for r in rows])
    broken = {f'{r["fault_kind"]}-{r["status"]}-{r["controller"]}': differences(r, g)
              for r, g in zip(rows, got)}
    assert {k: v for k, v in broken.items() if v} == {}
