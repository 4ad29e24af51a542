"""rfpt-sweep and rfpt-bench behave (their speed is measured by running them, not here)."""
import csv
import json

import pytest

from rfpt_common.paramspec import ParamError
from rfpt_tools import bench, sweep

pytestmark = pytest.mark.unit



def test_sweep_grid_table_heatmap_and_best(tmp_path, capsys):
    prefix = str(tmp_path / 's')
    assert sweep.main(['--grid', 'lambda_per_s=12,18', '--grid', 'steps=1,3', '--seconds', '2', '--out', prefix,
                       '--jobs', '2', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['runs'] == 4 and out['failed'] == 0
    rows = list(csv.DictReader(open(prefix + '.csv')))
    assert len(rows) == 4 and {r['steps'] for r in rows} == {'1', '3'}
    assert min(float(r['e_max']) for r in rows) == pytest.approx(out['best']['e_max'])
    assert (tmp_path / 's_heatmap.png').stat().st_size > 10_000


def test_sweep_list_and_bad_input(tmp_path, capsys):
    f = tmp_path / 'sets.json'
    f.write_text(json.dumps([{'inertia_kg_m2': 0.02}, {'inertia_kg_m2': 0.04, 'spring_enabled': True}]))
    assert sweep.main(['--list', str(f), '--seconds', '1', '--out', str(tmp_path / 'l'), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['runs'] == 2
    with pytest.raises(ParamError, match='inertia_kg_m2'):
        sweep.parse_grid(['inertia_kg_m2=0.02,-1'])
    assert sweep.main(['--grid', 'nope=1,2']) == 2
    assert "parameter 'nope'" in capsys.readouterr().err


def test_bench_step_reports_peers():
    res = bench.bench_controller_step(n=600, warmup=100)
    for key in ('controller_step_us', 'padasip_step_us', 'numpy_rls_step_us'):
        assert res[key]['p50'] > 0
    assert res['ratio_controller_vs_padasip'] > 0


def test_bench_cold_step_reports_both_regimes():
    res = bench.bench_cold_step(n=300, sleep_s=2e-4)['cold_step']
    for key in ('step_hot_us', 'step_after_sleep_us', 'plant_after_sleep_us'):
        assert res[key]['p50'] > 0
    assert res['ratio_after_sleep_vs_hot'] > 0


def test_textbook_rls_peer_is_a_correct_rls():
    import numpy as np

    from rfpt_controller.hammerstein import RecursiveLeastSquares

    rng = np.random.default_rng(2)
    x = rng.normal(size=(200, 11))
    y = x @ np.arange(11.0)
    a, b = bench.TextbookRls(11), RecursiveLeastSquares(11)
    for i in range(200):
        a.update(x[i], y[i])
        b.update(x[i], y[i])
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-9, atol=1e-9)
