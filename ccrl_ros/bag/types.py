"""Message definitions for the bag writer, usable on a machine without ROS.

A rosbag2 connection needs the type's message definition (``msgdef``, embedded in the MCAP
schema so that any reader can deserialize without ROS) and its RIHS01 hash (stored in
``metadata.yaml``; ``AnyReader`` recomputes it from the msgdef and refuses a mismatch).

* Message types (``pkg/msg/Name``) come from the rosbags ROS 2 Jazzy typestore, whose hashes
  equal the official ones.
* Service event types (``pkg/srv/Name_Event``, the topics ``*/_service_event`` of service
  introspection) are not in that store, and rosbags' ``.msg`` parser cannot express a
  ``pkg/srv/..`` name. They are written in the IDL format instead: one block per ``.idl``
  file (the service's Request/Response, a synthesised ``Name_Event`` struct, and every
  included message), with the ``//`` and ``#include`` lines removed because rosbags' IDL
  parser rejects them. These definitions ship inside the package (``_srv_event_defs.py``,
  generated once from the installed ``.idl`` files by ``python -m ccrl_ros.bag.types``) with
  the official hash from the installed ``.json`` type description; ``verify_shipped()``
  rehashes each one, and the tests compare against the ``.json`` files when ROS is present.
* Any other type (a custom package on a real ROS install) falls back to the installed
  ``.idl`` files at run time, if they can be found.

No rclpy import here: the analysis side and the salvage tool use this on machines without ROS.
"""
from __future__ import annotations

import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ccrl_ros.errors import BagError

IDL_SEP = '=' * 80 + '\n'
DATA_MODULE = Path(__file__).with_name('_srv_event_defs.py')


@lru_cache(maxsize=1)
def jazzy_store() -> Typestore:
    """The rosbags typestore of ROS 2 Jazzy (built once: it takes ~50 ms)."""
    return get_typestore(Stores.ROS2_JAZZY)


@lru_cache(maxsize=1)
def shipped_defs() -> dict[str, tuple[str, str]]:
    """``{event type: (official rihs01, IDL msgdef)}`` as committed in the package."""
    from ccrl_ros.bag._srv_event_defs import DEFS
    return dict(DEFS)


def connection_args(msgtype: str, *, allow_idl: bool = True) -> dict[str, str]:
    """Keyword arguments ``msgdef`` and ``rihs01`` for ``rosbags Writer.add_connection``.

    ``allow_idl=False`` forbids the run-time ``.idl`` fallback (used by the tests to prove the
    package is self-contained). Raises ``BagError`` if no definition can be found.
    """
    store = jazzy_store()
    if msgtype in store.fielddefs:
        msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        return {'msgdef': msgdef, 'rihs01': store.hash_rihs01(msgtype)}
    defs = shipped_defs()
    if msgtype in defs:
        rihs01, msgdef = defs[msgtype]
        return {'msgdef': msgdef, 'rihs01': rihs01}
    if allow_idl:
        blocks = idl_blocks(msgtype, share_dirs())
        if blocks is not None:
            msgdef = join_blocks(blocks)
            return {'msgdef': msgdef, 'rihs01': rihs01_from_msgdef(msgtype, msgdef)}
    raise BagError(f'no message definition for type {msgtype!r}: not in the ROS 2 Jazzy '
                   'typestore, not shipped with ccrl_ros, and no installed .idl file found')


@lru_cache(maxsize=256)
def rihs01_from_msgdef(msgtype: str, msgdef: str) -> str:
    """The RIHS01 hash a reader recomputes from ``msgdef`` (the same logic as AnyReader).

    Cached: parsing an IDL definition takes a few hundred ms and a salvage asks per channel.
    """
    store = get_typestore(Stores.EMPTY)
    store.register(types_from_msgdef(msgtype, msgdef))
    return store.hash_rihs01(msgtype)


def types_from_msgdef(msgtype: str, msgdef: str) -> dict:
    """Parse a rosbag2 msgdef (ros2msg text or concatenated IDL blocks) into rosbags types."""
    if msgdef.startswith(f'{IDL_SEP}IDL: '):
        typs: dict = {}
        for block in msgdef.split(IDL_SEP)[1:]:
            _hdr, idl = block.split('\n', 1)
            typs.update(get_types_from_idl(idl))
        return typs
    return dict(get_types_from_msg(msgdef, msgtype))


def share_dirs() -> list[Path]:
    """Where installed interface packages keep their ``msg``/``srv`` folders.

    ``AMENT_PREFIX_PATH`` is the ROS way; a pip-installed ROS (the wheels used here) does not
    set it, so the running interpreter's prefix is tried as well.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    out: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share.is_dir() and share not in out:
            out.append(share)
    return out


def _find(shares: list[Path], pkg: str, kind: str, name: str, ext: str) -> Path | None:
    for share in shares:
        path = share / pkg / kind / f'{name}.{ext}'
        if path.is_file():
            return path
    return None


_VERBATIM = re.compile(r'@verbatim\s*\((?:[^()"]|"(?:[^"\\]|\\.)*")*\)\s*')


def _clean_idl(text: str) -> str:
    # rosbags' IDL grammar has no preprocessor and no line comments. The @verbatim comment
    # annotations go too: they are not part of the type (nor of its hash), and rosbags' IDL
    # parser spends most of its time on them (a reader parses every msgdef on each open).
    text = re.sub(r'^\s*(//|#include).*\n', '', text, flags=re.M)
    text = _VERBATIM.sub('', text)
    return re.sub(r'\n\s*\n+', '\n', text)


def _event_struct(pkg: str, base: str) -> str:
    # Mirrors rosidl's generated X_Event (not present in the installed .idl in Jazzy).
    return (f'module {pkg} {{ module srv {{ struct {base}_Event {{\n'
            f'  service_msgs::msg::ServiceEventInfo info;\n'
            f'  sequence<{pkg}::srv::{base}_Request, 1> request;\n'
            f'  sequence<{pkg}::srv::{base}_Response, 1> response;\n'
            f'}}; }}; }};\n')


def idl_blocks(msgtype: str, shares: list[Path]) -> dict[str, str] | None:
    """``{'pkg/kind/Name': cleaned idl}`` for ``msgtype`` and all its includes, or None."""
    out: dict[str, str] = {}
    try:
        _collect(msgtype, shares, out)
    except FileNotFoundError:
        return None
    return out


def _collect(msgtype: str, shares: list[Path], out: dict[str, str]) -> None:
    pkg, kind, name = msgtype.split('/')
    if kind == 'srv':
        base = re.sub(r'_(Request|Response|Event)$', '', name)
        key = f'{pkg}/srv/{base}'
        if key in out:
            return
        path = _find(shares, pkg, 'srv', base, 'idl')
        if path is None:
            raise FileNotFoundError(key)
        raw = path.read_text()
        out[key] = _clean_idl(raw) + _event_struct(pkg, base)
        raw += '#include "service_msgs/msg/ServiceEventInfo.idl"\n'
    else:
        key = msgtype
        if key in out:
            return
        path = _find(shares, pkg, kind, name, 'idl')
        if path is None:
            raise FileNotFoundError(key)
        raw = path.read_text()
        out[key] = _clean_idl(raw)
    for dep_pkg, dep_kind, dep_name in re.findall(r'#include "(\w+)/(\w+)/(\w+)\.idl"', raw):
        _collect(f'{dep_pkg}/{dep_kind}/{dep_name}', shares, out)


def join_blocks(blocks: dict[str, str]) -> str:
    """The rosbag2 IDL msgdef: each block introduced by a separator line and ``IDL: name``."""
    return ''.join(f'{IDL_SEP}IDL: {key}\n{text}' for key, text in blocks.items())


def official_rihs01(msgtype: str, shares: list[Path]) -> str | None:
    """The hash rosidl generated for ``msgtype`` (from the installed ``.json``), if present."""
    pkg, kind, name = msgtype.split('/')
    base = re.sub(r'_(Request|Response|Event)$', '', name) if kind == 'srv' else name
    path = _find(shares, pkg, kind, base, 'json')
    if path is None:
        return None
    for entry in json.loads(path.read_text())['type_hashes']:
        if entry['type_name'] == msgtype:
            return str(entry['hash_string'])
    return None


def installed_event_types(shares: list[Path]) -> list[str]:
    """Every ``pkg/srv/Name_Event`` whose ``.idl`` is installed."""
    names = set()
    for share in shares:
        for idl in share.glob('*/srv/*.idl'):
            names.add(f'{idl.parent.parent.name}/srv/{idl.stem}_Event')
    return sorted(names)


def verify_shipped() -> list[str]:
    """Problems with the shipped definitions (empty if each rehashes to its official hash)."""
    problems = []
    for msgtype, (rihs01, msgdef) in shipped_defs().items():
        try:
            have = rihs01_from_msgdef(msgtype, msgdef)
        except Exception as err:  # noqa: BLE001 - a broken definition: reported, no crash
            problems.append(f'{msgtype}: does not parse: {err}')
            continue
        if have != rihs01:
            problems.append(f'{msgtype}: rehashes to {have}, official {rihs01}')
    return problems


def generate_module(shares: list[Path]) -> str:
    """Text of ``_srv_event_defs.py`` for every installed service, each hash-checked."""
    lines = [
        '"""Generated by ``python -m ccrl_ros.bag.types`` from the installed ROS 2 Jazzy .idl',
        'files; do not edit. ``{event type: (official rihs01, IDL msgdef)}``."""',
        '# ruff: noqa: E501',
        '',
        'DEFS = {',
    ]
    for msgtype in installed_event_types(shares):
        blocks = idl_blocks(msgtype, shares)
        official = official_rihs01(msgtype, shares)
        if blocks is None or official is None:
            raise BagError(f'{msgtype}: incomplete installation (.idl or .json missing)')
        msgdef = join_blocks(blocks)
        have = rihs01_from_msgdef(msgtype, msgdef)
        if have != official:
            raise BagError(f'{msgtype}: IDL msgdef hashes to {have}, official {official}')
        lines.append(f'    {msgtype!r}: (')
        lines.append(f'        {official!r},')
        lines.append(f'        {msgdef!r}),')
    lines.append('}')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Regenerate the shipped definitions (needs an installed ROS 2 Jazzy)."""
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else DATA_MODULE
    text = generate_module(share_dirs())
    out.write_text(text)
    print(f'wrote {out} ({len(installed_event_types(share_dirs()))} event types, '
          f'{len(text)} bytes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
