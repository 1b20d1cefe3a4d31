"""The options tables (core.options) and what is derived from them: config/ defaults,
docs/parameters.md, merging and checking of user overrides."""
import os

import pytest
import yaml

from ar_markers_correction.core.options import OptionTable, combine, option
from ar_markers_correction.core.pipeline import DEFAULTS, OPTIONS, EkfSlamPipeline, merge_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def node_tables():
    from ar_markers_correction.tools import options_doc   # imports no ROS module
    return options_doc.nodes()


def test_every_option_has_a_doc_a_group_and_a_valid_default():
    for _, _, tables in node_tables():
        for table in tables:
            for o in table:
                assert o.doc.strip() and o.group, o.name
                assert o.check(o.default) == o.default, o.name


def test_config_files_hold_every_option_with_its_default_and_nothing_else():
    for node, config, tables in node_tables():
        if config is None:
            continue
        with open(os.path.join(ROOT, config)) as f:
            values = yaml.safe_load(f)
        known = combine(node, *tables).defaults()
        assert sorted(values) == sorted(known), (config, set(values) ^ set(known))
        for key, default in known.items():
            assert values[key] == default, (config, key, values[key], default)


def test_parameters_doc_is_generated_from_the_tables():
    from ar_markers_correction.tools import options_doc
    with open(os.path.join(ROOT, 'docs', 'parameters.md')) as f:
        text = f.read()
    assert text == options_doc.markdown(), 'docs/parameters.md is stale: run scripts/options_doc'
    for _, _, tables in node_tables():
        for table in tables:
            for o in table:
                assert '| `%s` |' % o.name in text


def test_yaml_overrides_of_the_bundled_configs_are_known_options():
    for name in ('config/ekf_sim.yaml',):
        with open(os.path.join(ROOT, name)) as f:
            merge_params(yaml.safe_load(f))
    with open(os.path.join(ROOT, 'config', 'mrclam.yaml')) as f:
        merge_params(yaml.safe_load(f)['ekf'])


def test_merge_rejects_unknown_keys_bad_modes_and_bad_shapes():
    with pytest.raises(ValueError, match='unknown EKF parameter'):
        merge_params({'velocity_q': [1, 2, 3]})
    with pytest.raises(ValueError, match="integrator_noise must be one of 'twist', 'thesis'"):
        EkfSlamPipeline({'integrator_noise': 'magic'})
    with pytest.raises(ValueError, match='odom_twist_scale must be 3 numbers'):
        EkfSlamPipeline({'odom_twist_scale': [1.0, 1.0]})
    with pytest.raises(ValueError, match='max_dt must be a number'):
        merge_params({'max_dt': 'fast'})
    out = merge_params({'max_dt': 1, 'odom_twist_hold': 'next'})
    assert out['max_dt'] == 1 and out['odom_twist_hold'] == 'next'
    assert list(out) == list(DEFAULTS)


def test_defaults_are_copies():
    a = OPTIONS.defaults()
    a['velocity_Q'][0] = -1.0
    assert OPTIONS.defaults()['velocity_Q'][0] == 100.0 and DEFAULTS['velocity_Q'][0] == 100.0


def test_an_option_declared_twice_is_an_error():
    t = OptionTable('a', [option('x', 1.0, 'doc', group='g')])
    with pytest.raises(ValueError, match='declared twice'):
        combine('both', t, t)


def test_experimental_options_are_off_by_default():
    experimental = [o for o in OPTIONS if o.experimental]
    assert experimental and all(o.default in (False, 0, 0.0) for o in experimental)
