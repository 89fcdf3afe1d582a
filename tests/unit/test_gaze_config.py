"""config/gaze_controller.yaml against the parameters the node declares: every entry is a known
parameter with a valid value, and the shared and hierarchy entries carry their defaults."""

import math

from gaze_controller.controller import CONTROLLER_PARAMETERS
from gaze_controller.hierarchy import HierarchyParams, HierarchyStrategy
from gaze_controller.geometry import HeadGeometry
from gaze_controller.strategy import load_strategies
from head_kinematics.robot_model import HeadModel
import pytest
from support.rosgraph import node_parameters

NODE_LEVEL = {'use_sim_time', 'mode', 'strategy', 'eye_policy', 'base_frame', 'status_rate',
              'search_rate', 'joint_names'}


def flat_params():
    raw = node_parameters('gaze_controller')
    out = {}
    for key, value in raw.items():
        if isinstance(value, dict):
            out.update({f'{key}.{k}': v for k, v in value.items()})
        else:
            out[key] = value
    return out


def test_every_entry_is_a_declared_parameter_within_its_range():
    specs = {s.name: s for s in CONTROLLER_PARAMETERS}
    for cls in load_strategies().values():
        specs.update({s.name: s for s in cls.PARAMETERS})
    params = flat_params()
    for name, value in params.items():
        if name in NODE_LEVEL:
            continue
        assert name in specs, f'{name} is not a declared parameter'
        spec = specs[name]
        assert isinstance(value, type(spec.default)) or (
            isinstance(spec.default, float) and isinstance(value, int)), name
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                assert math.isfinite(v)
                assert spec.min_value is None or v >= spec.min_value, name
                assert spec.max_value is None or v <= spec.max_value, name
        if spec.choices:
            assert value in spec.choices, name
    assert params['mode'] == 'track' and params['strategy'] == 'hierarchy'
    assert params['use_sim_time'] is True


def test_shared_and_hierarchy_entries_are_the_defaults():
    params = flat_params()
    for spec in CONTROLLER_PARAMETERS + HierarchyStrategy.PARAMETERS:
        assert spec.name in params, f'{spec.name} missing from the file'
        if isinstance(spec.default, str):
            assert params[spec.name] == spec.default, spec.name
        else:
            assert params[spec.name] == pytest.approx(spec.default, rel=1e-12), spec.name
    HierarchyParams(params, HeadGeometry(HeadModel()))  # the file's combination is accepted
