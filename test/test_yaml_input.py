"""The one YAML reader (ccrl_ros/yaml_input.py): what each scalar means, and its limits at
their exact bounds. Pure: no ROS."""
from __future__ import annotations

import math

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ccrl_ros import yaml_input
from ccrl_ros.config import SessionConfig
from ccrl_ros.errors import ConfigError, WorldError
from ccrl_ros.yaml_input import read_yaml, read_yaml_mapping, read_yaml_text


def read(text: str):
    return read_yaml_text(text, 'test')


@pytest.mark.parametrize('text,value', [
    ('1', 1), ('-3', -3), ('+7', 7), ('0', 0), ('1.5', 1.5), ('-0.1', -0.1), ('.5', 0.5),
    ('5.', 5.0), ('1e-3', 0.001), ('1E3', 1000.0), ('2.5e+2', 250.0), ('1.0e-06', 1e-06),
    ('.inf', math.inf), ('-.Inf', -math.inf), ('+.INF', math.inf),
    ('true', True), ('False', False), ('TRUE', True), ('null', None), ('~', None), ('', None),
    # YAML 1.1 readings that YAML 1.2 does not have: text.
    ('1:30', '1:30'), ('0x10', '0x10'), ('010', '010'), ('0o17', '0o17'), ('0b101', '0b101'),
    ('1_000', '1_000'), ('yes', 'yes'), ('on', 'on'), ('No', 'No'), ('2001-12-14', '2001-12-14'),
    ('inf', 'inf'), ('I', 'I'), ('II', 'II'), ('"12"', '12'), ("'true'", 'true'),
    ('!!str 12', '12'), ('!!float 1', 1.0), ('!!int 12', 12), ('!!bool true', True),
    ('!!null ""', None),
])
def test_scalars_are_read_by_the_yaml12_core_schema_in_decimal(text: str, value) -> None:
    got = read(f'x: {text}\n')['x']
    assert got == value and type(got) is type(value), (text, got)


def test_nan_is_a_float_that_every_field_refuses() -> None:
    assert math.isnan(read('x: .nan')['x'])
    with pytest.raises(ConfigError, match='method.lam: got nan'):
        SessionConfig.from_mapping(read('method: {lam: .nan}'))


@pytest.mark.parametrize('text,needle', [
    ('x: 1e400', "'1e400' is beyond the largest float"),
    ('x: ' + '9' * 4001, 'an integer of 4001 digits'),
    ('x: !!int 1.5', "'1.5' is not a !!int"),
    ('x: !!binary aGk=', 'is not supported'),
    ('x: !!set {a, b}', 'is not supported'),
    ('x: !custom 1', "tag '!custom' is not supported"),
    ('? [a]\n: 1', 'a mapping key is a list, expected a name'),
    ('? {a: 1}\n: 1', 'a mapping key is a mapping, expected a name'),
    ('a: &l [1]\n*l : 2', 'a mapping key is a list or mapping (an alias)'),
    ('a: &x 1\nb: &x 2', 'anchor &x is defined twice (first at line 1)'),
    ('a: *nope', 'alias *nope has no anchor &nope before it'),
    ('a: [1, 2', 'malformed YAML at line'),
    ('a: b: c', 'malformed YAML at line 1'),
])
def test_refusals_are_one_line_naming_the_line(text: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        read_yaml_text(text, 'test', 'f.yaml')
    message = str(info.value)
    assert message.startswith('f.yaml: ') and needle in message and '\n' not in message, message


def test_an_alias_is_a_copy() -> None:
    """The result is a tree: changing one use of an anchor leaves the others alone."""
    data = read('a: &shared {tau: 0.1, list: [1, 2]}\nb: *shared\nc: [*shared]\n')
    assert data['a'] == data['b'] == data['c'][0]
    data['b']['list'].append(3)
    data['b']['tau'] = 9
    assert data['a'] == {'tau': 0.1, 'list': [1, 2]} and data['c'][0]['tau'] == 0.1


def test_duplicate_keys_name_the_dotted_key() -> None:
    cases = {
        'a: 1\nb: 2\na: 3\n': 'a: duplicate key at line 3 (first at line 1)',
        'advisors:\n- {tau: 1}\n- {tau: 1, tau: 2}\n':
            'advisors[1].tau: duplicate key at line 3 (first at line 3)',
        'm:\n  n:\n    k: 1\n    k: 2\n': 'm.n.k: duplicate key at line 4 (first at line 3)',
        '1: a\ntrue: b\n': 'duplicate key at line 2',  # equal as Python keys
    }
    for text, needle in cases.items():
        with pytest.raises(ConfigError) as info:
            read(text)
        assert needle in str(info.value), (text, str(info.value))


def test_depth_bound_is_exact() -> None:
    deep = yaml_input.MAX_DEPTH
    assert read('[' * deep + ']' * deep) is not None
    with pytest.raises(ConfigError, match=f'nested more than {deep} levels deep'):
        read('[' * (deep + 1) + ']' * (deep + 1))
    # An alias counts the depth of what it copies.
    inner = '[' * (deep - 1) + ']' * (deep - 1)
    with pytest.raises(ConfigError, match='alias \\*a nests more than'):
        read(f'a: &a {inner}\nb: [*a]\n')


def test_alias_bounds_are_exact(monkeypatch) -> None:
    monkeypatch.setattr(yaml_input, 'MAX_ALIASES', 3)
    assert read('a: &a 1\nb: [*a, *a, *a]')['b'] == [1, 1, 1]
    with pytest.raises(ConfigError, match='more than 3 aliases'):
        read('a: &a 1\nb: [*a, *a, *a, *a]')
    monkeypatch.setattr(yaml_input, 'MAX_ALIASES', 1000)
    monkeypatch.setattr(yaml_input, 'MAX_ALIAS_VALUES', 12)
    assert len(read('a: &a [1, 2, 3]\nb: [*a, *a, *a]')['b']) == 3  # 3 copies of 4 values
    with pytest.raises(ConfigError, match='aliases expand to more than 12 values'):
        read('a: &a [1, 2, 3]\nb: [*a, *a, *a, *a]')


def test_value_bound(monkeypatch) -> None:
    monkeypatch.setattr(yaml_input, 'MAX_VALUES', 5)
    assert read('[1, 2, 3, 4]') == [1, 2, 3, 4]  # the list and its four items
    with pytest.raises(ConfigError, match='more than 5 values'):
        read('[1, 2, 3, 4, 5]')


def test_size_cap_is_checked_before_parsing(tmp_path, monkeypatch) -> None:
    path = tmp_path / 'big.yaml'
    path.write_text('a: [' + '1, ' * 400 + '1]\n')
    size = path.stat().st_size
    monkeypatch.setattr(yaml_input, 'MAX_BYTES', size)
    assert len(read_yaml(path, 'test')['a']) == 401
    monkeypatch.setattr(yaml_input, 'MAX_BYTES', size - 1)
    parsed = []
    monkeypatch.setattr(yaml_input, '_LOADER', lambda text: parsed.append(text))
    with pytest.raises(ConfigError, match=f'{size} bytes, more than the {size - 1}'):
        read_yaml(path, 'test')
    with pytest.raises(ConfigError, match='more than the'):
        read_yaml_text('x' * size, 'test')
    assert parsed == []


def test_file_errors_name_the_file(tmp_path) -> None:
    with pytest.raises(WorldError, match='world: no world file at /nonexistent/w.yaml'):
        read_yaml('/nonexistent/w.yaml', 'world', error=WorldError)
    with pytest.raises(ConfigError, match='is a directory'):
        read_yaml(tmp_path, 'config')
    path = tmp_path / 'list.yaml'
    path.write_text('- 1\n')
    with pytest.raises(ConfigError, match='expected a mapping at the top level, got a list'):
        read_yaml_mapping(path, 'config')
    path.write_text('# nothing\n')
    assert read_yaml_mapping(path, 'config') == {}
    path.write_bytes('\ufeffa: 1\n'.encode('utf-8'))
    assert read_yaml_mapping(path, 'config') == {'a': 1}
    path.write_bytes('a: 1\n'.encode('utf-16'))
    with pytest.raises(ConfigError, match='UTF-16 text: expected UTF-8'):
        read_yaml(path, 'config')


@pytest.mark.parametrize('char', ['\x01', '\x1b', '\x7f', '\x9b', '\ufffe'])
def test_control_characters_are_refused(char: str) -> None:
    with pytest.raises(ConfigError, match=f'a control character \\(U\\+{ord(char):04X}\\) at '
                       'line 2'):
        read(f'a: 1\nb: "x{char}"\n')


def test_it_reads_what_pyyaml_dumps() -> None:
    """The nodes publish session_config and the world with yaml.safe_dump (and the launcher
    writes parameter files so): this reader gets every value back."""
    cfg = SessionConfig.from_mapping({'advisor': {'tau': 1e-6}, 'method': {'omega': math.inf},
                                      'env': {'reward_step': -1e6}, 'seed': 2 ** 63 - 1})
    text = yaml.safe_dump(cfg.to_mapping(), sort_keys=False)
    assert SessionConfig.from_mapping(read(text)) == cfg


def test_yaml11_reading_says_what_yaml11_would_read() -> None:
    reading = yaml_input.yaml11_reading
    assert 'sexagesimal' in reading('1:30') and 'hexadecimal' in reading('0x1F')
    assert 'octal' in reading('010') and 'binary' in reading('0b11')
    assert 'digit separators' in reading('1_000.5') and 'as true' in reading('Yes')
    assert reading('full') == reading('I') == reading('12:ab') == reading('_') == ''


def test_a_device_without_a_size_is_capped_too() -> None:
    with pytest.raises(ConfigError, match=f'{yaml_input.MAX_BYTES + 1} bytes, more than'):
        read_yaml('/dev/zero', 'config')


# --- properties --------------------------------------------------------------------------------

YAMLISH = st.text(alphabet=list('ab01:-[]{},&*!?|>#\'" \n\t.~<=%@`') + ['\x00', '\xff', 'é'],
                  max_size=120)
PLAIN = st.text(alphabet='abcdefghijklmnopqrstuvwxyzABCXYZ_', min_size=1, max_size=8)
DATA = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70),
              st.floats(allow_nan=False, allow_infinity=True), PLAIN),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(PLAIN, inner, max_size=4)),
    max_leaves=20)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(text=YAMLISH)
def test_any_text_is_a_value_or_one_config_error_line(text: str) -> None:
    try:
        read_yaml_text(text, 'test')
    except ConfigError as err:
        assert str(err) and '\n' not in str(err)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(data=DATA, flow=st.booleans())
def test_what_pyyaml_dumps_reads_back_the_same(data, flow: bool) -> None:
    text = yaml.safe_dump(data, default_flow_style=flow)
    assert read(text) == yaml.safe_load(text) == data


@pytest.mark.parametrize('text', ['1e3', '1E-5', 'Y', 'n', 'infinity', 'nan', 'NaN', '0x1p3',
                                  'yes', '1:30', '0x10', '010', '1_000', 'inf', '.5'])
def test_dump_quotes_every_text_some_reader_would_take_for_another_type(text):
    """safe_dump writes '1e3', 'Y' or 'infinity' plain: YAML 1.2 (our reader) reads 1000.0,
    rcl a boolean or a double. yaml_input.dump quotes them, and reads back as the text."""
    data = {'bag_path': text, 'topics': [text]}
    out = yaml_input.dump(data)
    assert yaml_input.read_yaml_text(out, 'params') == data
    assert yaml.safe_load(out) == data
    assert f"'{text}'" in out


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=st.characters(codec='utf-8', exclude_categories=('Cs', 'Cc')),
               max_size=12))
def test_dump_round_trips_any_text_through_every_reader(text):
    data = {'value': text, 'list': [text, 1, 2.5, True, None]}
    out = yaml_input.dump(data, sort_keys=False)
    assert yaml_input.read_yaml_text(out, 'params') == data
    assert yaml.safe_load(out) == data
    if not out.startswith(("value: '", 'value: "')):
        assert yaml_input.plain_reads_as_text(text)  # written plain only when safe to
