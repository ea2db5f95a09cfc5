"""The field checker (ccrl_ros/fields.py) reading whole input formats: the kinds a world file
needs (cells, lists of cells, free mappings), a declared set of fields (``check_fields``), a
sweep's grid axis (``check_values``), a launch argument's text (``from_text``) and a system
file's keys (``check_keys``). Pure."""
from __future__ import annotations

import math

import pytest

from ccrl_ros.core.world import WORLD_KEYS, world_fields
from ccrl_ros.engine.sweep.plan import FIELD_META, GRID_DEFAULTS, SCALAR_DEFAULTS
from ccrl_ros.errors import ConfigError, WorldError
from ccrl_ros.fields import (check_fields, check_value, check_values, count, flag, from_text,
                             int_list, items, mapping, number)
from ccrl_ros.launch_plan import ARGUMENT_FIELDS, ARGUMENTS

CELL = int_list('A cell.', 3, 0, 9)


@pytest.mark.parametrize('value', [[0, 0, 0], [9, 9, 9], [1.0, 2, 3]])
def test_a_cell_is_three_integers_in_the_grid(value):
    assert check_value('start', value, CELL) == [int(v) for v in value]


@pytest.mark.parametrize('value', [[0, 0], [0, 0, 10], [-1, 0, 0], [True, 0, 0], [0.5, 0, 0],
                                   'x', None, {'x': 1}])
def test_a_cell_outside_the_grid_or_malformed_is_refused_naming_the_range(value):
    with pytest.raises(ConfigError) as err:
        check_value('start', value, CELL, 'w.yaml')
    assert str(err.value).startswith('w.yaml: start: got ')
    assert str(err.value).endswith('allowed a list of 3 integers in [0, 9]')


def test_a_list_names_the_item_it_refuses():
    cells = items('Cells.', CELL)
    assert check_value('obstacles', [[1, 2, 3]], cells) == [[1, 2, 3]]
    with pytest.raises(ConfigError, match=r'^obstacles\[1\]: got \[1, 2, 30\], allowed a list'):
        check_value('obstacles', [[1, 2, 3], [1, 2, 30]], cells)
    with pytest.raises(ConfigError, match='^obstacles: got 3, allowed a list, each item a list '
                       r'of 3 integers in \[0, 9\]$'):
        check_value('obstacles', 3, cells)


def test_a_mapping_field_keeps_its_value_and_refuses_another_kind():
    assert check_value('generator', {'seed': 1}, mapping('Free.')) == {'seed': 1}
    with pytest.raises(ConfigError, match="^generator: got 'x', allowed a mapping$"):
        check_value('generator', 'x', mapping('Free.'))


def test_check_fields_reads_a_declared_set_and_names_the_bad_key():
    spec = {'n': count('A count.', 1, 5), 'on': flag('A flag.')}
    assert check_fields({'n': 2.0, 'on': True}, spec, 'thing') == {'n': 2, 'on': True}
    with pytest.raises(WorldError, match=r'^f.yaml: x.n: got 9, allowed an integer in \[1, 5\]$'):
        check_fields({'n': 9}, spec, 'thing', 'f.yaml', 'x.', error=WorldError)
    with pytest.raises(ConfigError, match='^x.m: unknown key, allowed: n, on$'):
        check_fields({'m': 1}, spec, 'thing', prefix='x.')
    with pytest.raises(ConfigError, match='^x.on: missing, allowed true or false$'):
        check_fields({'n': 1}, spec, 'thing', prefix='x.', required=('on',))
    with pytest.raises(ConfigError, match='^thing: expected a mapping of n, on$'):
        check_fields([1], spec, 'thing')


def test_check_values_takes_one_value_or_a_list_of_distinct_ones():
    tau = number('A temperature.', 0, 1, lo_open=True)
    assert check_values('tau', 0.5, tau) == [0.5]
    assert check_values('tau', [0.5, 1], tau) == [0.5, 1.0]
    with pytest.raises(ConfigError, match=r'^tau\[1\]: duplicate value 0.5$'):
        check_values('tau', [0.5, 0.5], tau)
    with pytest.raises(ConfigError, match=r'^tau: empty list, give at least one value: a '
                       r'number in \(0, 1\]$'):
        check_values('tau', [], tau)
    with pytest.raises(ConfigError, match=r'^tau\[0\]: got 0, allowed a number in \(0, 1\]$'):
        check_values('tau', [0], tau)


@pytest.mark.parametrize('text, value', [
    ('true', True), (' Yes ', True), ('1', True), ('ON', True), ('false', False), ('0', False),
    ('off', False), ('No', False)])
def test_a_flag_argument_reads_the_words_of_a_launch(text, value):
    assert from_text('record', text, flag('Record.')) is value


def test_a_text_argument_is_read_for_its_field_and_refused_as_given():
    seconds = number('Seconds.', 0.0, 3600.0)
    assert from_text('end_grace', ' 20 ', seconds) == 20.0
    assert from_text('advisors', '3', count('Advisors.', 1, 4)) == 3
    for text, field in (('5', count('Advisors.', 1, 4)), ('two', count('Advisors.', 1, 4)),
                        ('2.5', count('Advisors.', 1, 4)), ('nan', seconds),
                        ('inf', seconds), ('-1', seconds), ('maybe', flag('Record.'))):
        with pytest.raises(ConfigError) as err:
            from_text('arg', text, field, 'prog')
        assert str(err.value) == f'prog: arg: got {text!r}, allowed {field.describe()}'


def test_every_launch_argument_is_a_field_with_its_default_accepted():
    assert [a[0] for a in ARGUMENTS] == list(ARGUMENT_FIELDS)
    for name, default, doc in ARGUMENTS:
        assert doc == ARGUMENT_FIELDS[name].doc
        if default:
            from_text(name, default, ARGUMENT_FIELDS[name])


def test_the_world_fields_follow_the_grid_size():
    spec = world_fields(4)
    assert tuple(spec) == WORLD_KEYS
    assert spec['start'].describe() == 'a list of 3 integers in [0, 3]'
    assert spec['optimal_length'].describe() == 'an integer in [1, 64]'


def test_every_sweep_default_is_a_value_of_its_field():
    for key, default in {**GRID_DEFAULTS, **SCALAR_DEFAULTS}.items():
        value = check_values(key, default, FIELD_META[key])
        assert value and not any(isinstance(v, float) and math.isnan(v) for v in value)


def test_a_system_file_key_is_refused_by_the_one_key_check(tmp_path):
    from ccrl_ros.launcher.system import FIELDS, load_system
    path = tmp_path / 'system.yaml'
    path.write_text('sesion: {}\n')
    with pytest.raises(ConfigError) as err:
        load_system(str(path))
    assert str(err.value) == (f'{path}: sesion: unknown key, allowed: '
                              + ', '.join(sorted(FIELDS)))
    path.write_text('- session\n')
    with pytest.raises(ConfigError, match=r': system: expected a mapping') as err:
        load_system(str(path))
    assert '\n' not in str(err.value)
