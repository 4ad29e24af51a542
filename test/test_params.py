"""The one parameter spec: validation, YAML files generated from it, ROS param files."""
import math

import pytest

from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_controller.paramspec import ParamError, ParamSpec, load_ros_params_yaml
from rfpt_sim.params import PLANT_PARAMS, generated_files


def test_generated_files_are_current():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    for rel, text in generated_files().items():
        assert (root / rel).read_text(encoding='utf-8') == text, f'{rel} stale: run python -m rfpt_sim.params --write-config'


def test_config_yaml_round_trips_to_defaults():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    from rfpt_controller.params import CONTROLLER_NODE_PARAMS
    from rfpt_sim.params import SIM_NODE_PARAMS

    from rfpt_bridge.bridge_params import BRIDGE_PARAMS

    for node, tables in (('controller', (CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS)),
                         ('sim', (PLANT_PARAMS, SIM_NODE_PARAMS)), ('bridge', (BRIDGE_PARAMS,))):
        vals = load_ros_params_yaml(str(root / 'config' / f'{node}.yaml'), [node])
        assert set(vals) == {n for t in tables for n in t.names()}
        for table in tables:
            assert table.validate({k: v for k, v in vals.items() if k in table}) == table.defaults()


def test_paper_defaults():
    d = CONTROLLER_PARAMS.defaults()
    assert (d['lambda_per_s'], d['k_c'], d['b_c'], d['a_c'], d['steps']) == (15.0, 1e6, -1.0, 0.5e-6, 3)
    assert (d['deformation_start_step'], d['multistep_start_step'], d['rls_p0']) == (1500, 12500, 100.0)
    assert (d['hammerstein_n'], d['hammerstein_na'], d['hammerstein_nb']) == (2, 3, 3)


@pytest.mark.parametrize('spec, value, ok', [
    (ParamSpec('x', float, 1.0, '', '', min=0.0, exclusive_min=True), 0.0, False),
    (ParamSpec('x', float, 1.0, '', '', min=0.0), 0, True),
    (ParamSpec('x', float, 1.0, '', ''), math.nan, False),
    (ParamSpec('x', float, 1.0, '', ''), True, False),
    (ParamSpec('x', int, 1, '', '', max=3), 4, False),
    (ParamSpec('x', int, 1, '', ''), 2.5, False),
    (ParamSpec('x', int, 1, '', ''), '7', True),
    (ParamSpec('x', bool, True, '', ''), 1, False),
    (ParamSpec('x', str, 'a', '', '', choices=('a', 'b')), 'c', False),
])
def test_spec_coercion(spec, value, ok):
    if ok:
        spec.coerce(value)
    else:
        with pytest.raises(ParamError, match="parameter 'x'"):
            spec.coerce(value)


def test_validate_keeps_base_on_error():
    base = CONTROLLER_PARAMS.defaults()
    with pytest.raises(ParamError):
        CONTROLLER_PARAMS.validate({'lambda_per_s': 10.0, 'k_c': -5.0}, base=base)
    assert base == CONTROLLER_PARAMS.defaults()


def test_bad_params_file(tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text('controller:\n  steps: 3\n')
    with pytest.raises(ParamError, match='ros__parameters'):
        load_ros_params_yaml(str(f), ['controller'])
    with pytest.raises(ParamError, match='cannot read'):
        load_ros_params_yaml(str(tmp_path / 'missing.yaml'), ['controller'])
