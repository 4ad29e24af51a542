"""The one parameter spec: validation, YAML files generated from it, ROS param files."""
import math

import numpy as np
import pytest

from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_common.paramspec import ParamError, ParamSpec, load_ros_params_yaml
from rfpt_sim.params import PLANT_PARAMS
from rfpt_tools.paramdocs import generated_files

pytestmark = pytest.mark.unit



def test_generated_files_are_current():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    for rel, text in generated_files().items():
        assert (root / rel).read_text(encoding='utf-8') == text, f'{rel} stale: run python -m rfpt_tools.paramdocs --write-config'


def test_config_yaml_round_trips_to_defaults():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    from rfpt_controller.params import CONTROLLER_NODE_PARAMS
    from rfpt_sim.params import SIM_NODE_PARAMS

    from rfpt_bridge.bridge_params import BRIDGE_PARAMS
    from rfpt_record.recorder_params import RECORDER_PARAMS

    for node, tables in (('controller', (CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS)),
                         ('sim', (PLANT_PARAMS, SIM_NODE_PARAMS)), ('bridge', (BRIDGE_PARAMS,)),
                         ('recorder', (RECORDER_PARAMS,))):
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
    # numpy scalars count as the Python values they hold (sweeps and fits hand them over)
    (ParamSpec('x', float, 1.0, '', ''), np.float64(0.5), True),
    (ParamSpec('x', int, 1, '', ''), np.int64(2), True),
    (ParamSpec('x', bool, True, '', ''), np.bool_(False), True),
    (ParamSpec('x', bool, True, '', ''), np.int64(1), False),
    (ParamSpec('x', float, 1.0, '', ''), np.bool_(True), False),
    (ParamSpec('x', float, 1.0, '', ''), np.array([0.5]), False),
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


def _config_files():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    return sorted((root / 'config').glob('*.yaml'))


def test_config_files_load_with_rclpy_every_float_a_double():
    """rclpy's parameter-file loader (what ``ros2 param load`` uses) reads every float as DOUBLE."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_dict_from_yaml_file

    from rfpt_bridge.bridge_params import BRIDGE_PARAMS
    from rfpt_controller.params import CONTROLLER_NODE_PARAMS
    from rfpt_record.recorder_params import RECORDER_PARAMS
    from rfpt_sim.params import SIM_NODE_PARAMS

    tables = {'controller.yaml': (CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS),
              'sim.yaml': (PLANT_PARAMS, SIM_NODE_PARAMS), 'bridge.yaml': (BRIDGE_PARAMS,),
              'recorder.yaml': (RECORDER_PARAMS,), 'paper.yaml': (CONTROLLER_PARAMS,)}
    wanted = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
              bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING}
    import yaml

    files = _config_files()
    assert sorted(p.name for p in files) == sorted(tables)
    for path in files:
        specs = {s.name: s for t in tables[path.name] for s in t.specs}
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
        (section,) = doc.values()
        for name, value in section['ros__parameters'].items():  # PyYAML: the spec's type
            assert type(value) is specs[name].type, f'{path.name}: {name}: {value!r}'
        params = parameter_dict_from_yaml_file(str(path))
        assert set(params) == set(section['ros__parameters'])
        for name, msg in params.items():
            value = section['ros__parameters'][name]
            if specs[name].type is float and '.' not in str(value):
                # rclpy re-parses str(value): 5e-07 (A_c) comes back as the STRING '5e-07' (rclpy bug,
                # jazzy and rolling); the nodes' pre-set callback turns it into the double again
                assert msg.value.string_value == str(value), name
                continue
            assert msg.value.type == wanted[specs[name].type], f'{path.name}: {name} is type {msg.value.type}'


@pytest.mark.ros
def test_ros2_param_load_path_sets_every_value_on_a_namespaced_node(tmp_path):
    """What ``ros2 param load /t14ns/controller controller.yaml`` does: rclpy's loader, then set."""
    import rclpy
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

    from rfpt_controller.controller_node import ControllerNode

    text = next(p for p in _config_files() if p.name == 'controller.yaml').read_text(encoding='utf-8')
    changed = tmp_path / 'controller.yaml'
    changed.write_text(text.replace('a_c: 5.0e-07', 'a_c: 3.0e-07').replace('lambda_per_s: 15.0', 'lambda_per_s: 12.0'),
                       encoding='utf-8')
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, args=['--ros-args', '-r', '__ns:=/t14ns'])
    try:
        node = ControllerNode(context=ctx)
        try:
            msgs = parameter_dict_from_yaml_file(str(changed))
            writable = [Parameter.from_parameter_msg(m) for m in msgs.values()
                        if not node.describe_parameter(m.name).read_only]
            results = node.set_parameters(writable)
            assert all(r.successful for r in results), [r.reason for r in results if not r.successful]
            pending = node.params.take_pending()
            assert pending['a_c'] == 3e-07 and pending['lambda_per_s'] == 12.0
            # a wrong text is still rejected with a reason, the old value kept
            (bad,) = node.set_parameters([Parameter('a_c', Parameter.Type.STRING, 'fast')])
            assert not bad.successful and node.get_parameter('a_c').value == 3e-07
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.ros
def test_node_under_a_namespace_takes_the_shipped_file(tmp_path):
    """``/**/controller`` applies to ``/t14ns/controller``; a changed value is taken."""
    import rclpy

    from rfpt_controller.controller_node import ControllerNode

    text = next(p for p in _config_files() if p.name == 'controller.yaml').read_text(encoding='utf-8')
    assert 'lambda_per_s: 15.0' in text and 'a_c: 5.0e-07' in text
    changed = tmp_path / 'controller.yaml'
    changed.write_text(text.replace('lambda_per_s: 15.0', 'lambda_per_s: 9.5')
                       .replace('a_c: 5.0e-07', 'a_c: 2.5e-07'), encoding='utf-8')
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, args=['--ros-args', '-r', '__ns:=/t14ns', '--params-file', str(changed)])
    try:
        node = ControllerNode(context=ctx)
        try:
            assert node.get_fully_qualified_name() == '/t14ns/controller'
            assert node.get_parameter('lambda_per_s').value == 9.5
            assert node.get_parameter('a_c').value == 2.5e-07
            assert node.get_parameter('steps').value == 3
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize('key', ['controller', '/controller', '/**/controller', '/bench2/controller'])
def test_params_file_readers_accept_old_and_new_section_keys(tmp_path, key):
    from rfpt_common.paramspec import node_section_key

    f = tmp_path / 'p.yaml'
    f.write_text(f'{key}:\n  ros__parameters:\n    steps: 1\n    a_c: 2.5e-07\n'
                 f'/**:\n  ros__parameters:\n    k_c: 1000.0\n')
    vals = load_ros_params_yaml(str(f), ['controller'])
    assert vals == {'k_c': 1000.0, 'steps': 1, 'a_c': 2.5e-07}
    # with a namespace, only sections rcl would apply to that node ('controller' is '/controller')
    assert ('steps' in load_ros_params_yaml(str(f), ['controller'], namespace='/bench1')) == (key == '/**/controller')
    assert ('steps' in load_ros_params_yaml(str(f), ['controller'], namespace='/bench2')) == (
        key in ('/**/controller', '/bench2/controller'))
    assert ('steps' in load_ros_params_yaml(str(f), ['controller'], namespace='')) == (key != '/bench2/controller')
    assert node_section_key('controller') == '/**/controller'
    assert node_section_key('controller', '/bench2') == '/bench2/controller'


@pytest.mark.ros
def test_namespaced_node_diagnostics_period_and_param_dump(tmp_path):
    """Status name from the FQN; diagnostics_period_s takes effect at run time; ``rfpt-param dump``
    writes a section that applies to that node under its namespace (and floats rcl reads as doubles)."""
    import subprocess
    import sys
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from rfpt_controller.controller_node import ControllerNode
    from rfpt_common.node_params import diagnostic_status_name

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, args=['--ros-args', '-r', '__ns:=/t14dump', '-p', 'lambda_per_s:=11.0'])
    node = ControllerNode(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert diagnostic_status_name(node, 'loop') == '/t14dump/controller: loop'
        assert node.diag_timer.timer_period_ns == 500_000_000
        (res,) = node.set_parameters([Parameter('diagnostics_period_s', Parameter.Type.DOUBLE, 0.2)])
        assert res.successful and node.diag_timer.timer_period_ns == 200_000_000
        proc = subprocess.run([sys.executable, '-m', 'rfpt_tools.param_tool', '--namespace', '/t14dump',
                               'dump', 'controller', '--timeout', '20'], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert proc.stdout.startswith('/t14dump/controller:\n  ros__parameters:')
    assert 'a_c: 5.0e-07' in proc.stdout
    dump = tmp_path / 'dump.yaml'
    dump.write_text(proc.stdout, encoding='utf-8')
    vals = load_ros_params_yaml(str(dump), ['controller'], namespace='/t14dump')
    assert vals['lambda_per_s'] == 11.0 and vals['diagnostics_period_s'] == 0.2
    assert load_ros_params_yaml(str(dump), ['controller'], namespace='/other') == {}
