"""The one YAML reader of ccrl_ros: every file the project reads (run configs, sweep files,
world files, system files, ROS parameter files, bag metadata) and every YAML text it receives
goes through :func:`read_yaml` / :func:`read_yaml_text`, with the same limits and one reading of
every scalar. No rclpy.

Limits, checked while the file is parsed, before anything beyond them is built:

* at most ``MAX_BYTES`` bytes, checked before parsing (a text: characters);
* UTF-8 text with none of the characters YAML forbids (a NUL byte, other C0/C1 controls);
* nesting at most ``MAX_DEPTH`` deep (counted as lists and mappings inside each other);
* at most ``MAX_VALUES`` values, and at most ``MAX_ALIASES`` aliases adding at most
  ``MAX_ALIAS_VALUES`` values in all: an alias is a copy of what its anchor holds (the
  result is always a tree, never two names for one object), and the size of that copy is
  known from the anchor before it is made, so a "billion laughs" file is refused at the alias
  that would exceed the bound, in milliseconds;
* one document; mapping keys are scalars, each at most once in a mapping (the error names the
  key and both lines); no merge keys (``<<``, a YAML 1.1 feature), no tags beyond the core
  schema's (``!!str``, ``!!int``, ``!!float``, ``!!bool``, ``!!null``, ``!!seq``, ``!!map``).

Scalars are read by the YAML 1.2 core schema, restricted so that no accepted number means one
thing here and another to a YAML 1.1 reader (PyYAML's default, ROS's rcl parser); see
docs/reliability.md (Bad input). ``true``/``false`` (and their capitalised forms) are the
booleans, ``null``, ``~`` and nothing are null, decimal integers without leading zeros
(``-3``, ``200``) are integers, decimal numbers with a point or an exponent (``0.5``,
``1e-3``, ``.5``) and ``.inf``, ``-.inf``, ``.nan`` are floats; everything else is text. So
``1:30`` (90 in YAML 1.1), ``0x10``, ``010`` (8 in YAML 1.1), ``1_000``, ``yes`` and ``on``
are text, which a numeric or boolean field then refuses naming the field and its range
(``yaml11_reading`` says what a YAML 1.1 reader would have made of it); a number too
large for a float is refused here.

Every error is one ``ccrl_ros.errors.ConfigError`` line (or the subclass the caller
names) with the file, the line and what was wrong.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, NoReturn

import yaml

from ccrl_ros.errors import ConfigError, short_repr

MAX_BYTES = 2 * 1024 * 1024
"""Largest file read (2 MiB). The largest files the project writes are world files: a 64^3
world with 50,000 obstacles takes 727 kB (read in 2.6 s on a loaded machine)."""
MAX_DEPTH = 32
"""Deepest nesting of lists and mappings (bag metadata, the deepest file read, nests 9)."""
MAX_VALUES = 1_000_000
"""Most values (scalars, lists and mappings) of a document with every alias expanded."""
MAX_ALIASES = 1000
"""Most aliases (``*name``) in a document."""
MAX_ALIAS_VALUES = 10_000
"""Most values all the aliases of a document may add (each alias copies its anchor's)."""

_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
"""libyaml's event parser when PyYAML has it (4x faster); only its events are used."""

_CORE = 'tag:yaml.org,2002:'
_SCALAR_TAGS = {_CORE + t for t in ('str', 'int', 'float', 'bool', 'null')}
_SEQ_TAGS = {None, '!', _CORE + 'seq'}
_MAP_TAGS = {None, '!', _CORE + 'map'}

_NULL = re.compile(r'(~|null|Null|NULL|)\Z')
_TRUE = re.compile(r'(true|True|TRUE)\Z')
_FALSE = re.compile(r'(false|False|FALSE)\Z')
_INT = re.compile(r'[-+]?(0|[1-9][0-9]*)\Z')
_FLOAT = re.compile(r'[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?\Z')
_DIGITS = re.compile(r'[-+]?[0-9]+\Z')
_INF = re.compile(r'([-+]?)\.(inf|Inf|INF)\Z')
_NAN = re.compile(r'\.(nan|NaN|NAN)\Z')

# YAML 1.1 readings of texts that YAML 1.2 reads as text (yaml11_reading).
_Y11_BOOL = {'y': True, 'yes': True, 'on': True, 'n': False, 'no': False, 'off': False}
_Y11_SEXAGESIMAL = re.compile(r'([-+]?)([0-9][0-9_]*(?::[0-5]?[0-9])+)(\.[0-9_]*)?\Z')
_Y11_HEX = re.compile(r'[-+]?0x[0-9a-fA-F_]+\Z')
_Y11_OCTAL = re.compile(r'[-+]?0[0-7_]+\Z')
_Y11_BINARY = re.compile(r'[-+]?0b[01_]+\Z')
_Y11_UNDERSCORED = re.compile(r'[-+]?([0-9][0-9_]*)?(\.[0-9_]*)?([eE][-+][0-9]+)?\Z')

# What ROS's rcl parameter parser makes of a plain scalar (rcl_yaml_param_parser, get_value):
# the YAML 1.1 booleans, strtol(base 0) integers, strtod doubles, else a string.
_RCL_TRUE = {'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'}
_RCL_FALSE = {'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'}
_RCL_INT = re.compile(r'[-+]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)\Z')
_RCL_DOUBLE = re.compile(
    r'[-+]?(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?'
    r'|0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)([pP][-+]?[0-9]+)?'
    r'|[iI][nN][fF]([iI][nN][iI][tT][yY])?|[nN][aA][nN](\([0-9A-Za-z_]*\))?'
    r'|\.(nan|NaN|NAN|inf|Inf|INF))\Z')

# Characters YAML 1.2 does not allow in a stream (5.1, c-printable), BOM aside.
_FORBIDDEN = re.compile('[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x84\x86-\x9f'
                        '\ud800-\udfff\ufffe\uffff]')


def yaml11_reading(text: str) -> str:
    """What a YAML 1.1 reader (PyYAML, rcl) makes of ``text``, a plain scalar that ccrl_ros
    reads as text; '' if it is text there too. For error messages: ``got '1:30' (...)``."""
    if text.lower() in _Y11_BOOL:
        return f'YAML 1.1 reads it as {str(_Y11_BOOL[text.lower()]).lower()}; write true or false'
    what = ''
    if _Y11_SEXAGESIMAL.match(text):
        what = 'a sexagesimal number'
    elif _Y11_HEX.match(text):
        what = 'a hexadecimal number'
    elif _Y11_BINARY.match(text):
        what = 'a binary number'
    elif _Y11_OCTAL.match(text):
        what = 'an octal number'
    elif _Y11_UNDERSCORED.match(text) and '_' in text and any(c.isdigit() for c in text):
        what = 'a number with digit separators'
    if not what:
        return ''
    return f'text: YAML 1.1 reads it as {what}, YAML 1.2 as text; write the number in decimal'


def _rcl_value(text: str) -> tuple[str, Any]:
    """(type, value) of a plain scalar as rcl's parameter parser reads it."""
    if text in _RCL_TRUE:
        return 'a boolean', True
    if text in _RCL_FALSE:
        return 'a boolean', False
    if _RCL_INT.match(text):
        sign = -1 if text.startswith('-') else 1
        digits = text.lstrip('+-')
        if digits[:2] in ('0x', '0X'):
            value = int(digits, 16)
        elif len(digits) > 1 and digits[0] == '0':
            value = int(digits, 8)
        else:
            value = int(digits)
        if -2 ** 63 <= sign * value < 2 ** 63:
            return 'an integer', sign * value
    if _RCL_DOUBLE.match(text):
        clean = text.replace('.inf', 'inf').replace('.Inf', 'inf').replace('.INF', 'inf')
        clean = re.sub(r'^([-+]?)\.(nan|NaN|NAN)$', r'\1nan', clean)
        clean = re.sub(r'\(.*\)$', '', clean)
        try:
            double = float.fromhex(clean) if 'x' in clean.lower() else float(clean)
        except (ValueError, OverflowError):
            double = math.nan
        return 'a double', double
    return 'a string', text


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


@dataclass
class _Open:
    """A list or mapping being built."""

    value: Any
    anchor: str | None
    line: int
    size: int = 1
    """Values inside it so far, itself included, aliases expanded."""
    height: int = 1
    """Nesting levels it spans (a list of scalars: 1)."""
    key: Any = None
    have_key: bool = False
    lines: dict = field(default_factory=dict)
    """Mapping: key -> the line it was given on."""


@dataclass
class _Anchored:
    value: Any
    size: int
    height: int


def _copy(value: Any) -> Any:
    if isinstance(value, list):
        return [_copy(v) for v in value]
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    return value


class _Builder:
    """Turns the parser's events into Python values, checking the limits on the way."""

    def __init__(self, ros_params: bool) -> None:
        self.ros_params = ros_params
        self.stack: list[_Open] = []
        self.anchors: dict[str, _Anchored] = {}
        self.anchor_lines: dict[str, int] = {}
        self.values = 0
        self.aliases = 0
        self.alias_values = 0
        self.documents = 0
        self.result: Any = None

    @staticmethod
    def fail(message: str, field: str | None = None) -> NoReturn:
        raise _Failure(message, field)

    # -- the event loop -----------------------------------------------------------------------
    def run(self, parser: Any) -> Any:
        while True:
            event = parser.get_event()
            line = event.start_mark.line + 1 if event.start_mark is not None else 0
            if isinstance(event, yaml.ScalarEvent):
                self.add(self.scalar(event, line), 1, 0, line, event.anchor)
            elif isinstance(event, yaml.AliasEvent):
                self.alias(event.anchor, line)
            elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                self.start(event, line)
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                done = self.stack.pop()
                self.add(done.value, done.size, done.height, done.line, done.anchor, done)
            elif isinstance(event, yaml.DocumentStartEvent):
                self.documents += 1
                if self.documents > 1:
                    self.fail(f'line {line}: a second YAML document (---): expected one')
            elif isinstance(event, yaml.StreamEndEvent):
                return self.result

    def start(self, event: Any, line: int) -> None:
        is_map = isinstance(event, yaml.MappingStartEvent)
        kind = 'mapping' if is_map else 'list'
        if event.tag not in (_MAP_TAGS if is_map else _SEQ_TAGS):
            self.fail(f'line {line}: tag {short_repr(event.tag)} is not supported')
        self.key_position(kind, line)
        depth = len(self.stack) + 1
        if depth > MAX_DEPTH:
            self.fail(f'line {line}: nested more than {MAX_DEPTH} levels deep')
        self.count(1, line)
        self.define(event.anchor, line)
        self.stack.append(_Open({} if is_map else [], event.anchor, line))

    def key_position(self, kind: str, line: int) -> None:
        top = self.stack[-1] if self.stack else None
        if top is not None and isinstance(top.value, dict) and not top.have_key:
            self.fail(f'line {line}: a mapping key is a {kind}, expected a name')

    def define(self, anchor: str | None, line: int) -> None:
        if anchor is None:
            return
        if anchor in self.anchor_lines:
            self.fail(f'line {line}: anchor &{anchor} is defined twice (first at line '
                      f'{self.anchor_lines[anchor]})')
        self.anchor_lines[anchor] = line

    def count(self, n: int, line: int) -> None:
        self.values += n
        if self.values > MAX_VALUES:
            self.fail(f'line {line}: more than {MAX_VALUES} values (aliases expanded)')

    def alias(self, anchor: str, line: int) -> None:
        self.aliases += 1
        if self.aliases > MAX_ALIASES:
            self.fail(f'line {line}: more than {MAX_ALIASES} aliases')
        target = self.anchors.get(anchor)
        if target is None:
            if anchor in self.anchor_lines:
                self.fail(f'line {line}: alias *{anchor} inside its own anchor (a recursive '
                          'structure)')
            self.fail(f'line {line}: alias *{anchor} has no anchor &{anchor} before it')
        if target.height:
            self.key_position('list or mapping (an alias)', line)
        if len(self.stack) + target.height > MAX_DEPTH:
            self.fail(f'line {line}: alias *{anchor} nests more than {MAX_DEPTH} levels deep')
        self.alias_values += target.size
        if self.alias_values > MAX_ALIAS_VALUES:  # before the copy is built
            self.fail(f'line {line}: aliases expand to more than {MAX_ALIAS_VALUES} values')
        self.count(target.size, line)
        self.add(_copy(target.value), target.size, target.height, line, None)

    def add(self, value: Any, size: int, height: int, line: int, anchor: str | None,
            done: _Open | None = None) -> None:
        if anchor is not None:
            if done is None:  # a scalar's anchor (a collection's was defined at its start)
                self.define(anchor, line)
            self.anchors[anchor] = _Anchored(value, size, height)
        if not self.stack:
            self.result = value
            return
        top = self.stack[-1]
        top.size += size
        top.height = max(top.height, height + 1)
        if isinstance(top.value, list):
            top.value.append(value)
        elif not top.have_key:
            if value in top.lines:
                self.fail(f'duplicate key at line {line} (first at line {top.lines[value]})',
                          self.key_path(value))
            top.key, top.have_key = value, True
            top.lines[value] = line
        else:
            top.value[top.key] = value
            top.have_key = False

    def key_path(self, key: Any) -> str:
        """The dotted name of ``key`` in the top mapping, e.g. ``method.lam`` or
        ``advisors[1].tau``."""
        path = ''
        for frame in self.stack:
            if isinstance(frame.value, list):
                path += f'[{len(frame.value)}]'
            elif frame.have_key:
                path += ('.' if path else '') + short_repr(frame.key).strip("'")
        return path + ('.' if path else '') + short_repr(key).strip("'")

    # -- scalars ------------------------------------------------------------------------------
    def scalar(self, event: Any, line: int) -> Any:
        self.count(1, line)
        text, tag = event.value, event.tag
        top = self.stack[-1] if self.stack else None
        is_key = top is not None and isinstance(top.value, dict) and not top.have_key
        if tag is None and event.implicit[0]:  # plain and untagged: resolve
            if is_key and text == '<<':
                self.fail(f'line {line}: a merge key (<<) is YAML 1.1 only; write the keys '
                          'out')
            value = self.resolve(text, line)
            if self.ros_params and not is_key:
                self.check_rcl(text, value, line)
            return value
        if tag is None or tag == '!' or tag == _CORE + 'str':
            return text
        if tag not in _SCALAR_TAGS:
            self.fail(f'line {line}: tag {short_repr(tag)} is not supported')
        value = self.resolve(text, line)
        want = {'int': int, 'float': float, 'bool': bool, 'null': type(None)}[tag[len(_CORE):]]
        if want is float and type(value) is int:
            return float(value)
        if type(value) is not want:
            self.fail(f'line {line}: {short_repr(text)} is not a !!{tag[len(_CORE):]}')
        return value

    def resolve(self, text: str, line: int) -> Any:
        if _NULL.match(text):
            return None
        if _TRUE.match(text):
            return True
        if _FALSE.match(text):
            return False
        if _INT.match(text):
            if len(text) > 4000:
                self.fail(f'line {line}: an integer of {len(text)} digits')
            return int(text)
        if _FLOAT.match(text) and not _DIGITS.match(text):
            value = float(text)
            if math.isinf(value):
                self.fail(f'line {line}: {short_repr(text)} is beyond the largest float '
                          '(1.8e308); use .inf for infinity')
            return value
        inf = _INF.match(text)
        if inf:
            return -math.inf if inf.group(1) == '-' else math.inf
        if _NAN.match(text):
            return math.nan
        return text

    def check_rcl(self, text: str, value: Any, line: int) -> None:
        kind, theirs = _rcl_value(text)
        if kind == 'a string' and value is None:
            self.fail(f'line {line}: {"no value" if not text else short_repr(text)} is null '
                      'in YAML 1.2 but not to rcl (the ROS parameter parser): give a value')
        if kind == 'a string' or _same(value, theirs):
            return
        if kind == 'a double' and isinstance(value, (str, float)):
            try:
                if _same(float(value), theirs):
                    return  # e.g. inf: the same number once the field reads it
            except ValueError:
                pass
        ours = 'text' if isinstance(value, str) else short_repr(value)
        self.fail(f'line {line}: {short_repr(text)} is {kind} ({short_repr(theirs)}) to rcl '
                  f'(the ROS parameter parser) but {ours} in YAML 1.2: quote it for text, or '
                  'write a decimal number or true/false')


class _Failure(Exception):
    """A limit or rule broken: ``message``, and the field it names (the input's by default)."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field


def _decode(data: bytes, what: str, source: str, error: type) -> str:
    if data[:2] in (b'\xff\xfe', b'\xfe\xff'):
        raise error(what, 'UTF-16 text: expected UTF-8', source)
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        line = data.count(b'\n', 0, err.start) + 1
        raise error(what, f'not UTF-8 text (byte {err.start}, line {line}): expected a YAML '
                    'file', source) from None


def read_yaml_text(text: str | bytes, what: str, source: str = '',
                   error: type[ConfigError] = ConfigError, ros_params: bool = False) -> Any:
    """The value of one YAML document ``text`` (None if empty), within the module's limits.

    ``what`` names the input in the error (``config``, ``sweep``, ``world``, ...), ``source``
    the file; ``error`` is the ConfigError subclass raised. ``ros_params``: also refuse every
    plain scalar that ROS's rcl parser reads differently (``yes``, ``010``, ``0x10``, ``~``), as
    the nodes' parameter files are read by both."""
    if len(text) > MAX_BYTES:
        raise error(what, f'{len(text)} bytes, more than the {MAX_BYTES} a YAML input may '
                    'have', source)
    if isinstance(text, bytes):
        text = _decode(text, what, source, error)
    bad = _FORBIDDEN.search(text)
    if bad:
        line = text.count('\n', 0, bad.start()) + 1
        name = 'a NUL byte' if bad.group() == '\x00' else 'a control character'
        raise error(what, f'{name} (U+{ord(bad.group()):04X}) at line {line}: not YAML text',
                    source)

    builder = _Builder(ros_params)
    parser = _LOADER(text)
    try:
        return builder.run(parser)
    except _Failure as failure:
        raise error(failure.field or what, failure.message, source) from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = err.problem or err.context or 'not YAML'
        if 'maximum nesting depth' in problem and mark:  # libyaml's bound (1000), met first
            raise error(what, f'line {mark.line + 1}: nested more than {MAX_DEPTH} levels '
                        'deep', source) from None
        raise error(what, f'malformed YAML{where}: {problem}', source) from None
    except yaml.YAMLError as err:
        raise error(what, f'malformed YAML: {err}', source) from None
    finally:
        parser.dispose()


def read_yaml(path: str | os.PathLike, what: str, error: type[ConfigError] = ConfigError,
              ros_params: bool = False) -> Any:
    """The value of the YAML file ``path`` (None if empty): at most :data:`MAX_BYTES` bytes,
    checked before parsing; see :func:`read_yaml_text`."""
    source = os.fspath(path)
    try:
        with open(source, 'rb') as fh:
            size = os.fstat(fh.fileno()).st_size
            data = b'' if size > MAX_BYTES else fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise error(what, f'no {what} file at {source}') from None
    except IsADirectoryError:
        raise error(what, f'{source} is a directory, expected a YAML file') from None
    except OSError as err:
        raise error(what, f'cannot read {source}: {err.strerror}') from None
    except ValueError as err:  # a NUL in the path
        raise error(what, f'cannot read {short_repr(source)}: {err}') from None
    if size > MAX_BYTES or len(data) > MAX_BYTES:  # a pipe or device has no size: its bytes
        raise error(what, f'{max(size, len(data))} bytes, more than the {MAX_BYTES} a YAML '
                    'file may have', source)
    return read_yaml_text(data, what, source, error, ros_params)


def read_yaml_mapping(path: str | os.PathLike, what: str,
                      error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """A YAML file that holds a mapping ({} if empty); see :func:`read_yaml`."""
    data = read_yaml(path, what, error)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(what, f'expected a mapping at the top level, got a '
                    f'{type(data).__name__}', os.fspath(path))
    return data


def plain_reads_as_text(text: str) -> bool:
    """Whether ``text`` written as a plain (unquoted) scalar is read back as this text by
    every reader of our files: this module (YAML 1.2), PyYAML (YAML 1.1) and rcl."""
    yaml12 = (_NULL, _TRUE, _FALSE, _INT, _FLOAT, _INF, _NAN)
    return (not any(p.match(text) for p in yaml12) and not yaml11_reading(text)
            and _rcl_value(text)[0] == 'a string')


class _Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper, quoting every text that some reader would take for another type:
    PyYAML quotes what YAML 1.1 resolves (``yes``, ``1:30``, ``0x10``), but writes ``1e3``,
    ``Y`` or ``infinity`` plain, which YAML 1.2 or rcl read as a number or a boolean."""


def _represent_str(dumper: yaml.SafeDumper, text: str) -> yaml.ScalarNode:
    if not plain_reads_as_text(text):
        return dumper.represent_scalar(_CORE + 'str', text, style="'")
    return yaml.SafeDumper.represent_str(dumper, text)


_Dumper.add_representer(str, _represent_str)


def dump(data: Any, stream: Any = None, **options: Any) -> Any:
    """``yaml.safe_dump`` whose output every reader of our files reads back as ``data``
    (:func:`read_yaml_text`, PyYAML, rcl's parameter parser); the text if ``stream`` is None."""
    return yaml.dump(data, stream, Dumper=_Dumper, **options)
