"""Our bags are ordinary rosbag2 MCAP bags: every reader at hand reads the same messages.

Two bags: one written here through ``ccrl_ros.bag.writer.BagWriter`` (a whole synthetic CCRL
session: strings, arrays, diagnostics, the IDL-defined service events), one recorded by the
recorder node in a real ``ccrl launch`` session. Each is read by our reader, by rosbags'
``AnyReader``, by ``mcap``'s seeking and streaming readers (CRCs validated), by
``mcap-ros2-support``'s CDR decoder (an implementation independent of rosbags) and, where
node and npm are installed, by Foxglove's ``@mcap/core`` (its indexed reader, CRCs
validated); every message is compared byte for byte. rosbag2 itself cannot be installed
here, so its part is checked by format: metadata.yaml as rosbag2 (version 9) writes it, the
ros2 profile, the schema and message encodings, the QoS metadata and the type hashes.
"""
from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from mcap.reader import NonSeekingReader, make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import parse_qos

from ccrl_ros.bag.reader import open_bag
from ccrl_ros.bag.types import connection_args

MCAP_CORE = '@mcap/core@2'
NPM_CACHE = Path(os.environ.get('CCRL_NPM_DIR', Path.home() / '.cache' / 'ccrl_ros' / 'npm'))
READ_JS = r"""
const fs = require('fs');
const { McapIndexedReader } = require(process.argv[2]);
async function main() {
  const fd = await fs.promises.open(process.argv[3], 'r');
  const size = (await fd.stat()).size;
  const readable = {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buf = Buffer.alloc(Number(length));
      await fd.read(buf, 0, Number(length), Number(offset));
      return new Uint8Array(buf.buffer, buf.byteOffset, buf.length);
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable });
  const lines = [];
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    lines.push(JSON.stringify({ topic: reader.channelsById.get(m.channelId).topic,
      log: m.logTime.toString(), pub: m.publishTime.toString(),
      data: Buffer.from(m.data).toString('base64') }));
  }
  console.log(JSON.stringify({ profile: reader.header.profile,
    schemas: [...reader.schemasById.values()].map((s) => [s.name, s.encoding]) }));
  for (const line of lines) console.log(line);
  await fd.close();
}
main().catch((e) => { console.error(String((e && e.message) || e)); process.exit(3); });
"""


@pytest.fixture(scope='module',
                params=['written', pytest.param('recorded', marks=pytest.mark.ros)])
def bag(request, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp(request.param)
    if request.param == 'written':
        from test_analysis_bags import CASES, write_session_bag
        write_session_bag(CASES['ccrl_limited'], root / 'bag')
        return root / 'bag'
    pytest.importorskip('rclpy')
    from test_bag_integrity import SESSION, record_session
    return record_session(root, dict(SESSION, episodes=10)) / 'bag'


def written(bag: Path) -> bool:
    """Whether ``bag`` is the written one (whose session has advice calls; the recorded
    10-episode one may have none)."""
    return bag.parent.name.startswith('written')


def mcap_file(bag: Path) -> Path:
    (path,) = sorted(bag.glob('*.mcap'))
    return path


def ordered(messages):
    """The multiset of (topic, log time, bytes), after checking the log-time order."""
    times = [m[1] for m in messages]
    assert times == sorted(times), 'not in log-time order'
    return sorted(messages)


@pytest.fixture(scope='module')
def ours(bag):
    with open_bag(bag) as opened:
        assert opened.warnings == []
        return ordered([(t, s, bytes(d)) for t, s, d in opened.raw_messages()])


def test_rosbags_anyreader_reads_and_deserializes_the_same_messages(bag, ours):
    with AnyReader([bag]) as reader:   # checks every type hash against its definition
        got = []
        for conn, stamp, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            got.append((conn.topic, stamp, bytes(raw)))
    assert ordered(got) == ours and ours


def test_mcap_readers_read_the_same_messages_with_valid_crcs(bag, ours):
    with mcap_file(bag).open('rb') as fobj:
        reader = make_reader(fobj, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        seeking = [(c.topic, m.log_time, bytes(m.data))
                   for _s, c, m in reader.iter_messages(log_time_order=True)]
    assert ordered(seeking) == ours
    with mcap_file(bag).open('rb') as fobj:   # a stream: also the data section's CRC
        streaming = [(c.topic, m.log_time, bytes(m.data)) for _s, c, m in
                     NonSeekingReader(fobj, validate_crcs=True).iter_messages()]
    assert ordered(streaming) == ours


def _same_fields(ref, msg, where) -> None:
    for field in ('data', 'name', 'message', 'level', 'hardware_id'):
        if hasattr(ref, field):
            a, b = getattr(ref, field), getattr(msg, field)
            same = a == b if isinstance(a, (str, int, float)) else list(a) == list(b)
            assert same, (where, field, a, b)


def test_mcap_ros2_support_decodes_every_message_as_rosbags_does(bag):
    # mcap-ros2-support reads ros2msg schemas; the service events' ros2idl it leaves alone.
    from mcap_ros2.decoder import DecoderFactory
    with AnyReader([bag]) as reader:
        mine = {(c.topic, s): reader.deserialize(raw, c.msgtype)
                for c, s, raw in reader.messages()}
    factory, decoders = DecoderFactory(), {}
    decoded = idl = 0
    with mcap_file(bag).open('rb') as fobj:
        for schema, channel, message in make_reader(fobj).iter_messages():
            if schema.encoding != 'ros2msg':
                assert schema.name.endswith('_Event'), schema.name
                idl += 1
                continue
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
            msg = decoders[channel.id](message.data)
            _same_fields(mine[(channel.topic, message.log_time)], msg, channel.topic)
            decoded += 1
    assert decoded and decoded + idl == len(mine)
    assert idl or not written(bag), 'the written session has service events'


def test_mcap_with_our_decoder_factory_decodes_every_message_as_rosbags_does(bag):
    # The mcap library's own decoding loop (iter_decoded_messages), with
    # ccrl_ros.bag.decoder.DecoderFactory: every topic, the service events included.
    from ccrl_ros.bag.decoder import DecoderFactory
    with AnyReader([bag]) as reader:
        mine = {(c.topic, s): reader.deserialize(raw, c.msgtype)
                for c, s, raw in reader.messages()}
    events = 0
    with mcap_file(bag).open('rb') as fobj:
        got = list(make_reader(fobj, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages())
    for schema, channel, message, msg in got:
        ref = mine[(channel.topic, message.log_time)]
        if schema.name.endswith('_Event'):
            events += 1
            assert int(msg.info.event_type) == int(ref.info.event_type)
            assert [p.name for r in msg.request for p in r.parameters] == \
                [p.name for r in ref.request for p in r.parameters]
            assert [x.reason for r in msg.response for x in r.results] == \
                [x.reason for r in ref.response for x in r.results]
        else:
            _same_fields(ref, msg, channel.topic)
    assert len(got) == len(mine)
    assert events or not written(bag), 'the written session has service events'


def test_mcap_ros2_support_cannot_decode_a_service_event_in_any_encoding():
    # Why the factory above exists: mcap-ros2-support's vendored rosidl_adapter rejects a
    # message named ..._Event (it strips only _Request, _Response and the action suffixes),
    # so no schema encoding, rosbag2's own ros2msg included, makes it decode a service
    # event topic. If a release accepts the name, storing the events as ros2msg is worth
    # trying again (docs/analysis.md, "Reading a bag with other tools").
    from mcap_ros2._dynamic import generate_dynamic
    from mcap_ros2._vendor.rosidl_adapter.parser import InvalidResourceName
    text = ('service_msgs/ServiceEventInfo info\nstd_srvs/Trigger_Request[<=1] request\n'
            'std_srvs/Trigger_Response[<=1] response\n')
    with pytest.raises(InvalidResourceName, match="'Trigger_Event' is an invalid message"):
        generate_dynamic('std_srvs/srv/Trigger_Event', text)


def mcap_core() -> Path:
    """The installed @mcap/core (npm, cached); skips where node or npm are missing."""
    if shutil.which('node') is None or shutil.which('npm') is None:
        pytest.skip("node/npm not installed: Foxglove's @mcap/core reader not tried")
    module = NPM_CACHE / 'node_modules' / '@mcap' / 'core'
    if not (module / 'package.json').is_file():
        NPM_CACHE.mkdir(parents=True, exist_ok=True)
        out = subprocess.run(['npm', 'install', '--no-audit', '--no-fund', '--silent',
                              '--prefix', str(NPM_CACHE), MCAP_CORE], capture_output=True,
                             text=True, timeout=300)
        if out.returncode != 0 or not (module / 'package.json').is_file():
            pytest.skip(f'npm could not install {MCAP_CORE}: {out.stderr.strip()[-200:]}')
    return module


def test_foxglove_mcap_core_reads_the_same_messages(bag, ours, tmp_path):
    module = mcap_core()
    script = tmp_path / 'read.cjs'
    script.write_text(READ_JS)
    out = subprocess.run(['node', str(script), str(module), str(mcap_file(bag))],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    head, *lines = out.stdout.splitlines()
    info = json.loads(head)
    assert info['profile'] == 'ros2'
    assert {enc for _name, enc in info['schemas']} <= {'ros2msg', 'ros2idl'}
    got = [json.loads(line) for line in lines]
    assert ordered([(m['topic'], int(m['log']), base64.b64decode(m['data']))
                    for m in got]) == ours
    with mcap_file(bag).open('rb') as fobj:   # the publish times too
        pub = sorted((c.topic, m.log_time, m.publish_time)
                     for _s, c, m in make_reader(fobj).iter_messages())
    assert sorted((m['topic'], int(m['log']), int(m['pub'])) for m in got) == pub


def test_the_bag_is_in_rosbag2s_format(bag, ours):
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == [mcap_file(bag).name]
    assert info['message_count'] == len(ours)
    assert info['starting_time']['nanoseconds_since_epoch'] == min(m[1] for m in ours)
    assert info['duration']['nanoseconds'] == max(m[1] for m in ours) - min(m[1] for m in ours)
    assert info['files'][0]['path'] == mcap_file(bag).name
    assert info['files'][0]['message_count'] == len(ours)
    assert {'compression_format', 'compression_mode', 'custom_data', 'ros_distro'} <= set(info)
    counts: dict[str, int] = {}
    for topic, _s, _d in ours:
        counts[topic] = counts.get(topic, 0) + 1
    qos_keys = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert entry['message_count'] == counts.get(meta['name'], 0)
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == connection_args(meta['type'])['rihs01']
        assert meta['type_description_hash'].startswith('RIHS01_')
        for profile in meta['offered_qos_profiles']:
            assert set(profile) == qos_keys
    # The MCAP side of the ros2 profile: schemas, encodings, QoS metadata per channel.
    with mcap_file(bag).open('rb') as fobj:
        summary = make_reader(fobj).get_summary()
    types = {s.id: s for s in summary.schemas.values()}
    for channel in summary.channels.values():
        schema = types[channel.schema_id]
        assert channel.message_encoding == 'cdr'
        assert schema.encoding == ('ros2idl' if schema.name.split('/')[1] == 'srv'
                                   else 'ros2msg')
        assert schema.data.decode() == connection_args(schema.name)['msgdef']
        qos = parse_qos(channel.metadata['offered_qos_profiles'])
        assert isinstance(qos, list)


def test_log_and_publish_times(bag):
    # The recorder stamps a message when it receives it; the MCAP publish time is that
    # stamp too (as rosbags wrote it): never zero, never after the log time.
    with mcap_file(bag).open('rb') as fobj:
        times = [(m.log_time, m.publish_time) for _s, _c, m in make_reader(fobj).iter_messages()]
    assert times and all(0 < pub <= log for log, pub in times)
