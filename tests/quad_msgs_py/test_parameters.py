"""The run configuration as ROS 2 parameters (quad_msgs_py.parameters; docs/configuration.md
"ROS parameters"): the parameter file rcl's own parser accepts, the names each node
declares, the conversion of `quad set`'s text, the `param` event's detail."""
import json

import pytest
import rclpy
import yaml
from rclpy.node import Node

from quad_bringup.config import ConfigError, load_parameter_file, resolve, to_parameter_file
from quad_msgs_py import callbacks
from quad_msgs_py import parameters as P
from quad_msgs_py.faults import FaultState
from quad_msgs_py.quadnode import ConfigurationMismatch, QuadNode, _plain


def _rcl_parameters(params_file, node_names, extra_args=()) -> dict:
    """{node: {name: value}} as rcl parses the file (rclpy's --params-file handling)."""
    context = rclpy.Context()
    rclpy.init(context=context, args=['test', '--ros-args', '--params-file', str(params_file),
                                      *extra_args])
    try:
        out = {}
        for name in node_names:
            node = Node(name, context=context,
                        automatically_declare_parameters_from_overrides=True)
            out[name] = {p: _plain(node.get_parameter(p).value) for p in node._parameters
                         if p not in ('use_sim_time', 'start_type_description_service')}
            node.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=context)


def test_rcl_rejects_the_overlay_format_and_accepts_the_parameter_file(tmp_path):
    cfg = resolve(None, ['run.observer_classes.pacer=observer_fixtures:Pacer'])
    overlay = tmp_path / 'config.yaml'                 # `quad config show`: the overlay format
    overlay.write_text(to_parameter_file(resolve(None)))
    with pytest.raises(Exception, match='ros__parameters'):   # observer_classes: {}
        _rcl_parameters(overlay, ['plant'])
    params = tmp_path / 'params.yaml'
    params.write_text(P.node_parameter_file(cfg))
    nodes = ['plant', 'controller', 'recorder', *cfg['run']['observers']]
    parsed = _rcl_parameters(params, nodes)
    for name in nodes:
        own, shared = P.node_parameters(cfg, name)
        assert parsed[name] == {**own, **shared}, name
    # what each node declares: its own section unprefixed, the shared sections prefixed
    assert parsed['smo']['k2'] == cfg['smo']['k2']
    assert parsed['smo']['plant.noise.variance'] == cfg['plant']['noise']['variance']
    assert parsed['plant']['actuator.delay_s'] == cfg['plant']['actuator']['delay_s']
    assert parsed['controller']['reference.x_m'] == cfg['controller']['reference']['x_m']
    assert parsed['recorder']['run.case'] == 'A'
    assert parsed['recorder']['run.observer_classes.pacer'] == 'observer_fixtures:Pacer'
    assert parsed['plant']['vehicle.cases.B.mass'] == cfg['vehicle']['cases']['B']['mass']
    assert not any(k.startswith('training') for node in parsed.values() for k in node)
    assert 'k2' not in parsed['plant'] and 'kp' not in parsed['smo']


def test_every_typed_value_round_trips_through_the_names():
    cfg = resolve(None)
    for section in ('plant', 'controller', 'smo', 'mlnn', 'ekf', 'run', 'vehicle'):
        flat = P.flatten(cfg[section])
        assert P.unflatten(flat) == _typed(cfg[section]), section


def _typed(section):
    out = {}
    for key, value in section.items():
        if isinstance(value, dict):
            if value:
                out[key] = _typed(value)
        elif P.parameter_kind(value) is not None:
            out[key] = value
    return out


@pytest.mark.parametrize('value, kind', [
    (True, 'bool'), (3, 'integer'), (0.5, 'double'), ('A', 'string'),
    ([1.0, 2], 'double_array'), ([1, 2], 'integer_array'), (['a'], 'string_array'),
    ([True], 'bool_array'), ([], None), ({}, None), (None, None), (['a', 1], None)])
def test_parameter_kinds(value, kind):
    assert P.parameter_kind(value) == kind


def test_integers_given_for_floats_stay_floats():
    """ROS types are strict and taken from the value: --set mlnn.rate_scale=1 must still
    declare a double (the configuration keeps the default's number type)."""
    cfg = resolve(None, ['mlnn.rate_scale=1', 'smo.k2=[1, 1, 1, 2, 2, 2]', 'run.seed=4'])
    assert cfg['mlnn']['rate_scale'] == 1.0 and isinstance(cfg['mlnn']['rate_scale'], float)
    assert all(isinstance(v, float) for v in cfg['smo']['k2'])
    assert isinstance(cfg['run']['seed'], int)


@pytest.mark.parametrize('text, kind, value', [
    ('0.7', 'double', 0.7), ('1', 'double', 1.0), ('3', 'integer', 3), ('3.0', 'integer', 3),
    ('true', 'bool', True), ('hello', 'string', 'hello'), ('[1, 2.5]', 'double_array', [1.0, 2.5]),
    ('[1,2]', 'integer_array', [1, 2]), ('[a, b]', 'string_array', ['a', 'b'])])
def test_quad_set_converts_to_the_declared_type(text, kind, value):
    got = P.convert_text(text, kind)
    assert got == value and type(got) is type(value)
    if isinstance(value, list):
        assert all(type(a) is type(b) for a, b in zip(got, value))


@pytest.mark.parametrize('text, kind, words', [
    ('abc', 'double', 'is a double'), ('true', 'double', 'is a double'),
    ('nan', 'double', 'is a double'), ('2.5', 'integer', 'is a integer'),
    ('3', 'double_array', 'give a non-empty list'), ('[]', 'double_array', 'non-empty list'),
    ('[1, x]', 'double_array', r'\[1\] is a double'), ('1', 'bool', 'is a bool'),
    ('[1', 'double_array', 'cannot parse')])
def test_quad_set_refuses_text_of_another_type(text, kind, words):
    with pytest.raises(ValueError, match=words):
        P.convert_text(text, kind, 'x')


def test_param_event_detail_round_trips():
    detail = P.param_detail(2000, {'k2': [0.5, 0.6], 'reference': {'x_m': 2.0}})
    assert detail.startswith('from step 2000: ')
    assert P.parse_param_detail(detail) == (2000, {'k2': [0.5, 0.6], 'reference': {'x_m': 2.0}})
    for bad in ('switch smo -> ekf', 'from step x: {}', 'from step 3: [1]'):
        with pytest.raises(ValueError):
            P.parse_param_detail(bad)


class BareNode(QuadNode):
    """A QuadNode with its configuration and nothing else (no topics, no handshake): what
    declare_configuration and the parameter callback need."""

    def __init__(self, name: str, context, cfg: dict):
        self.faults, self._all_publishers = FaultState([], 200.0), []   # (as QuadNode's)
        Node.__init__(self, name, context=context)
        self.config = json.loads(json.dumps(cfg))
        self.rate_hz = 200.0
        self._own_section = None
        self._diag_pub = None
        self._last_stamp_ns = 0
        self.event_counts = {}


def test_a_node_whose_parameter_file_disagrees_with_its_configuration_does_not_start(tmp_path):
    cfg = resolve(None)
    params = tmp_path / 'params.yaml'
    doc = yaml.safe_load(P.node_parameter_file(cfg))
    doc['/**']['ros__parameters']['run.case'] = 'B'
    params.write_text(yaml.safe_dump(doc))
    context = rclpy.Context()
    rclpy.init(context=context, args=['t', '--ros-args', '--params-file', str(params)])
    try:
        node = BareNode('plant', context, cfg)
        with pytest.raises(ConfigurationMismatch, match="run.case: the parameter file gives 'B'"):
            node.declare_configuration()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_a_request_setting_a_handled_key_and_gains_together_is_all_or_nothing():
    """The controller's `feedback` (its own check_handled / apply_handled) and its gains (the
    core's reconfigure) in one SetParametersAtomically request: a refused switch leaves the
    gains, a refused gain leaves the feedback, both good take both at the same step."""
    from rclpy.parameter import Parameter

    from quad_smc.controller import SlidingModeController, controller_model
    cfg = resolve(None)
    context = rclpy.Context()
    rclpy.init(context=context, args=['t'])
    try:
        class Probe(BareNode):
            def __init__(self):
                super().__init__('controller', context, cfg)
                self.core = SlidingModeController(cfg['controller'], controller_model(cfg),
                                                  1 / 200)
                self.feedback, self.switched = cfg['controller']['feedback'], []

            def check_handled(self, values):
                return None if values['feedback'] in ('smo', 'ekf') else 'unknown observer'

            def apply_handled(self, values):
                self.switched.append(values['feedback'])

            def live_step(self):
                return 7

            def live_change(self, changes):
                self.core.reconfigure(changes)

        node = Probe()
        node.declare_configuration(node.core.live_keys + ('feedback',), handled=('feedback',))
        kp = list(cfg['controller']['kp'])
        good, bad = [2 * v for v in kp], [-1.0] * len(kp)

        def atomically(feedback, gains):
            return node.set_parameters_atomically([
                Parameter('feedback', Parameter.Type.STRING, feedback),
                Parameter('kp', Parameter.Type.DOUBLE_ARRAY, gains)])

        refused = atomically('nope', good)
        assert not refused.successful and refused.reason == 'unknown observer'
        assert list(node.core.kp) == kp and node.switched == [] and not node.event_counts
        refused = atomically('ekf', bad)
        assert not refused.successful and 'kp' in refused.reason
        assert list(node.core.kp) == kp and node.switched == [] and not node.event_counts
        assert list(node.get_parameter('kp').value) == kp
        assert node.get_parameter('feedback').value == cfg['controller']['feedback']
        taken = atomically('ekf', good)
        assert taken.successful, taken.reason
        assert list(node.core.kp) == good and node.switched == ['ekf']
        assert node.event_counts == {'param': 1} and node.config['controller']['kp'] == good
        assert node.get_parameter('feedback').value == 'ekf'
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_every_callback_is_guarded_and_told_to_the_container_watch():
    """QuadNode's callbacks as the executor calls them: told to the container's watch while
    they run (node, callback, since), nothing while the node is frozen or once finished."""
    cfg = resolve(None)
    context = rclpy.Context()
    rclpy.init(context=context, args=['t'])
    watch = callbacks.CallbackWatch()
    callbacks.ACTIVE = watch
    try:
        node = BareNode('smo', context, cfg)
        node.finished = False
        seen = []
        timer = node.create_timer(3600.0, lambda: seen.append((watch.node, watch.callback)))
        assert timer.callback() is None and watch.node is None      # returned: nobody runs
        assert seen == [('smo', '<lambda> (timer 3600 s)')] and watch.since > 0
        node.faults.frozen = True
        timer.callback()
        node.faults.frozen, node.finished = False, True
        timer.callback()
        assert len(seen) == 1
        node.destroy_node()
    finally:
        callbacks.ACTIVE = None
        rclpy.try_shutdown(context=context)
