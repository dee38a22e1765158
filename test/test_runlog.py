"""Run logs: CDR bytes against mcap_ros2, round trips, independent readers, rosbag2
metadata, exclusive run names, cut-off files (copied and SIGKILLed), and IO failures."""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import ReadDataStream, breakup_chunk
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from pc_robust_ros.core.errors import ArgumentError
from pc_robust_ros.core.result import to_jsonable
from pc_robust_ros.runs import RunLogError, RunReader, RunWriter, cdr
from pc_robust_ros.runs import writer as writer_module
from pc_robust_ros.runs.errors import MessageError
from pc_robust_ros.runs.metadata import model_metadata, versions_metadata
from pc_robust_ros.runs.reader import RunCorruptError
from pc_robust_ros.runs.schema import (
    FLOAT64,
    FLOAT64_MULTIARRAY,
    GAIN_LABELS,
    MESSAGE_TYPES,
    STATE_LABELS,
    STRING,
)

T0 = 1_700_000_000_000_000_000
DT_NS = 10_000_000


def mcap_ros2_encoder(type_name):
    t = MESSAGE_TYPES[type_name]
    return serialize_dynamic(t.name, t.definition)[t.name]


def mcap_ros2_decoder(type_name):
    from mcap_ros2._dynamic import generate_dynamic

    t = MESSAGE_TYPES[type_name]
    return generate_dynamic(t.name, t.definition)[t.name]


# -- CDR ------------------------------------------------------------------------------

@pytest.mark.parametrize('labels', [('rows', 'cols'), ('samples', 'states'), ('', 'abcd')])
def test_float64_multiarray_bytes_match_mcap_ros2(rng, labels):
    M = rng.standard_normal((3, 4))
    ref = mcap_ros2_encoder(FLOAT64_MULTIARRAY)(NS(
        layout=NS(dim=[NS(label=labels[0], size=3, stride=12),
                       NS(label=labels[1], size=4, stride=4)], data_offset=0),
        data=M.ravel().tolist()))
    mine = cdr.encode_matrix(M, labels)
    assert mine == ref
    back = mcap_ros2_decoder(FLOAT64_MULTIARRAY)(mine)
    assert [(d.label, d.size, d.stride) for d in back.layout.dim] == [
        (labels[0], 3, 12), (labels[1], 4, 4)]
    assert back.layout.data_offset == 0 and list(back.data) == M.ravel().tolist()
    dec = cdr.decode_float64_multiarray(ref)
    assert dec.labels == labels and np.array_equal(dec.matrix(labels), M)


def test_scalar_and_string_bytes_match_mcap_ros2():
    for text in ('', 'hello', '{"tr_y": 1.5, "ok": true}', 'Δ ~ U[-1, 1]'):
        assert cdr.encode_string(text) == mcap_ros2_encoder(STRING)(NS(data=text))
        assert cdr.decode_string(mcap_ros2_encoder(STRING)(NS(data=text))) == text
    for value in (0.0, -1.5, 1e300, float('inf')):
        assert cdr.encode_float64(value) == mcap_ros2_encoder(FLOAT64)(NS(data=value))
        assert cdr.decode_float64(cdr.encode_float64(value)) == value


def test_layout_is_checked():
    good = cdr.encode_float64_multiarray(np.arange(6.0), [('rows', 2, 6), ('cols', 3, 3)])
    assert cdr.decode_float64_multiarray(good).array.shape == (2, 3)
    with pytest.raises(MessageError, match='strides must be'):
        cdr.decode_float64_multiarray(
            cdr.encode_float64_multiarray(np.arange(6.0), [('rows', 2, 3), ('cols', 3, 1)]))
    with pytest.raises(MessageError, match='data has 5 values'):
        cdr.decode_float64_multiarray(
            cdr.encode_float64_multiarray(np.arange(5.0), [('rows', 2, 6), ('cols', 3, 3)]))
    with pytest.raises(MessageError, match='ends inside'):
        cdr.decode_float64_multiarray(good[:-3])
    with pytest.raises(MessageError, match='little-endian'):
        cdr.decode_float64_multiarray(b'\x00\x00\x00\x00' + good[4:])
    with pytest.raises(MessageError, match='labels must be'):
        cdr.decode_float64_multiarray(good).matrix(STATE_LABELS)
    # An offset skips leading values, as MultiArrayLayout documents.
    offset = cdr.encode_float64_multiarray(np.arange(7.0), [('a', 2, 6), ('b', 3, 3)], 1)
    assert np.array_equal(cdr.decode_float64_multiarray(offset).array,
                          np.arange(1.0, 7.0).reshape(2, 3))


# -- writing and reading ------------------------------------------------------------

def write_run(log_dir, *, steps=50, samples=7, n=5, flush_every=None, chunk_size=4096,
              stamp='2026_01_02-03_04_05', close=True):
    """A small run like the simulator node's; returns the writer and what was written."""
    gen = np.random.default_rng(11)
    K = gen.standard_normal((2, n))
    X = gen.standard_normal((steps, samples, n))
    w = RunWriter(log_dir, 'pc', stamp=stamp, chunk_size=chunk_size, flush_period_s=None,
                  metadata={'model': {'hash': 'abc', 'n': n}, 'seed': {'seed': '7'},
                            'run': {'dt': 0.01, 'samples': samples}})
    w.add_topic('/sim/gain', FLOAT64_MULTIARRAY, qos='latched', labels=GAIN_LABELS)
    w.add_topic('/sim/states', FLOAT64_MULTIARRAY, qos='reliable', labels=STATE_LABELS)
    w.add_topic('/sim/time', FLOAT64, qos='sensor_data')
    w.add_topic('/sim/report', STRING, qos='latched')
    w.write_matrix('/sim/gain', K, log_time_ns=T0)
    for k in range(steps):
        w.write_matrix('/sim/states', X[k], log_time_ns=T0 + k * DT_NS)
        w.write_float64('/sim/time', k * 0.01, log_time_ns=T0 + k * DT_NS)
        if flush_every and (k + 1) % flush_every == 0:
            w.flush()
    # Written last but logged first: readers order by log time.
    report = {'design': 'pc', 'tr_y': 1.25, 'bad': float('nan')}
    w.write_string('/sim/report', json.dumps(to_jsonable(report), allow_nan=False,
                                             sort_keys=True), log_time_ns=T0 - 1)
    if close:
        w.close()
    return w, K, X


def test_round_trip(tmp_path):
    w, K, X = write_run(tmp_path / 'runs')
    assert w.path == tmp_path / 'runs' / '2026_01_02-03_04_05_pc'
    assert w.mcap_path == w.path / '2026_01_02-03_04_05_pc_0.mcap'
    w.close()  # idempotent
    for where in (w.path, w.mcap_path):
        r = RunReader(where)
        assert not r.truncated and r.warnings == []
        assert r.header[0] == 'ros2'
        assert {t.name: (t.type, t.count) for t in r.topics.values()} == {
            '/sim/gain': (FLOAT64_MULTIARRAY, 1), '/sim/states': (FLOAT64_MULTIARRAY, 50),
            '/sim/time': (FLOAT64, 50), '/sim/report': (STRING, 1)}
        assert r.metadata['model'] == {'hash': 'abc', 'n': '5'}
        assert r.metadata['seed'] == {'seed': '7'}
        assert r.metadata['run'] == {'dt': '0.01', 'samples': '7'}
        msgs = list(r.messages())
        times = [m.log_time_ns for m in msgs]
        assert times == sorted(times) and msgs[0].topic == '/sim/report'
        assert msgs[0].payload == '{"bad": null, "design": "pc", "tr_y": 1.25}'
        assert np.array_equal(msgs[1].payload.matrix(GAIN_LABELS), K)
        states = [m for m in msgs if m.topic == '/sim/states']
        assert [m.sequence for m in states] == list(range(50))
        assert all(np.array_equal(m.payload.array, X[k]) for k, m in enumerate(states))
    run = RunReader(w.path)
    s = run.series('/sim/states')
    assert s.labels == STATE_LABELS and np.array_equal(s.values, X)
    assert np.array_equal(s.log_time_ns, T0 + DT_NS * np.arange(50))
    assert np.array_equal(run.series('/sim/time').values, 0.01 * np.arange(50))
    assert np.array_equal(run.series('/sim/gain').values[0], K)
    with pytest.raises(RunLogError, match='labels must be'):
        RunReader(w.path).series('/sim/states', labels=GAIN_LABELS)
    with pytest.raises(ArgumentError, match='no such topics'):
        list(RunReader(w.path).messages('/nope'))


def test_independent_reader_decodes_the_same_values(tmp_path):
    w, K, X = write_run(tmp_path)
    with open(w.mcap_path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        got = {'/sim/states': [], '/sim/gain': [], '/sim/time': [], '/sim/report': []}
        for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=True):
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            got[channel.topic].append((message.log_time, ros))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == 'ros2'
    assert summary.statistics.message_count == 102
    assert sorted(s.name for s in summary.schemas.values()) == sorted(
        {FLOAT64_MULTIARRAY, FLOAT64, STRING})
    for k, (t, ros) in enumerate(got['/sim/states']):
        assert t == T0 + k * DT_NS
        dims = [(d.label, d.size, d.stride) for d in ros.layout.dim]
        assert dims == [('samples', 7, 35), ('states', 5, 5)] and ros.layout.data_offset == 0
        assert np.array_equal(np.array(ros.data).reshape(7, 5), X[k])
    (_, gain), = got['/sim/gain']
    assert [(d.label, d.size, d.stride) for d in gain.layout.dim] == [
        ('rows', 2, 10), ('cols', 5, 5)]
    assert np.array_equal(np.array(gain.data).reshape(2, 5), K)
    assert [ros.data for _, ros in got['/sim/time']] == [k * 0.01 for k in range(50)]
    assert got['/sim/report'][0][1].data.startswith('{"bad": null')
    assert meta['seed'] == {'seed': '7'}
    # The rosbag2 record that `ros2 bag info file.mcap` reads, with the QoS of each channel.
    bag = yaml.safe_load(meta['rosbag2']['serialized_metadata'])
    assert bag['version'] == 9 and bag['message_count'] == 102
    qos = {c.topic: yaml.safe_load(c.metadata['offered_qos_profiles'])[0]
           for c in summary.channels.values()}
    assert qos['/sim/gain']['durability'] == 'transient_local' and qos['/sim/gain']['depth'] == 1
    assert qos['/sim/states']['durability'] == 'volatile'
    assert qos['/sim/time']['reliability'] == 'best_effort'
    assert {c.metadata['topic_type_hash'] for c in summary.channels.values()} == {
        MESSAGE_TYPES[t].type_hash for t in (FLOAT64_MULTIARRAY, FLOAT64, STRING)}


def test_metadata_yaml_lists_the_topics_and_counts_of_the_file(tmp_path):
    w, _, _ = write_run(tmp_path)
    info = yaml.safe_load((w.path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    with open(w.mcap_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    stats = summary.statistics
    counts = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
    types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['message_count'] == stats.message_count == 102
    assert info['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
    assert info['duration']['nanoseconds'] == stats.message_end_time - stats.message_start_time
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == [w.mcap_path.name]
    assert info['files'][0]['path'] == w.mcap_path.name
    assert info['files'][0]['message_count'] == 102
    listed = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert {k: t['message_count'] for k, t in listed.items()} == counts
    assert {k: t['topic_metadata']['type'] for k, t in listed.items()} == types
    for t in listed.values():
        tm = t['topic_metadata']
        assert tm['serialization_format'] == 'cdr'
        assert tm['type_description_hash'] == MESSAGE_TYPES[tm['type']].type_hash
        (qos,) = tm['offered_qos_profiles']  # a YAML list in version 9, not a string
        assert set(qos) == {'history', 'depth', 'reliability', 'durability', 'deadline',
                            'lifespan', 'liveliness', 'liveliness_lease_duration',
                            'avoid_ros_namespace_conventions'}
        assert qos['history'] == 'keep_last' and qos['liveliness'] == 'automatic'
    gain_qos = listed['/sim/gain']['topic_metadata']['offered_qos_profiles'][0]
    assert (gain_qos['reliability'], gain_qos['durability'], gain_qos['depth']) == (
        'reliable', 'transient_local', 1)
    assert info['custom_data']['design'] == 'pc'


@pytest.mark.parametrize('compression', ['lz4', 'zstd'])
def test_compressed_chunks_read_back(tmp_path, compression):
    pytest.importorskip({'lz4': 'lz4', 'zstd': 'zstandard'}[compression])
    with RunWriter(tmp_path, 'pc', stamp='c', compression=compression) as w:
        w.add_topic('/sim/states', FLOAT64_MULTIARRAY, labels=STATE_LABELS)
        for k in range(30):
            w.write_matrix('/sim/states', np.full((4, 5), float(k)), log_time_ns=T0 + k)
    s = RunReader(w.path).series('/sim/states', STATE_LABELS)
    assert np.array_equal(s.values[:, 0, 0], np.arange(30.0))
    with open(w.mcap_path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert {c.compression for c in reader.get_summary().chunk_indexes} == {compression}
        assert sum(1 for _ in reader.iter_decoded_messages()) == 30


def test_model_and_version_records(tmp_path, f16):
    meta = {'model': model_metadata(f16), 'versions': versions_metadata()}
    with RunWriter(tmp_path, 'pc', metadata=meta) as w:
        pass
    got = RunReader(w.path).metadata
    assert got['model']['hash'] == f16.hash and got['model']['n'] == '5'
    assert json.loads(got['model']['model.A']) == f16.source['model.A']
    assert got['model']['model.uncertainty.names'] == '["d"]'
    assert set(got['versions']) >= {'python', 'numpy', 'mcap'}
    assert RunReader(w.path).message_count == 0


def test_an_existing_run_is_never_overwritten(tmp_path):
    first, _, _ = write_run(tmp_path)
    before = {p: p.read_bytes() for p in first.path.iterdir()}
    second, _, _ = write_run(tmp_path, steps=3)
    third = RunWriter(tmp_path, 'pc', stamp='2026_01_02-03_04_05')
    third.close()
    assert second.path.name == '2026_01_02-03_04_05_pc_1'
    assert second.mcap_path.name == '2026_01_02-03_04_05_pc_1_0.mcap'
    assert third.path.name == '2026_01_02-03_04_05_pc_2'
    assert {p: p.read_bytes() for p in first.path.iterdir()} == before
    assert RunReader(second.path).topics['/sim/states'].count == 3
    assert RunReader(third.path).message_count == 0


# -- cut-off files --------------------------------------------------------------------

def chunks_of(path):
    """(end offset, messages) of every chunk, from mcap's own summary and chunk parser."""
    out = []
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset + 9)  # opcode and length
            records = breakup_chunk(Chunk.read(ReadDataStream(f)))
            msgs = [(r.log_time, bytes(r.data)) for r in records if hasattr(r, 'log_time')]
            out.append((ci.chunk_start_offset + ci.chunk_length, msgs))
    return out, summary


def test_a_cut_off_file_is_read_up_to_its_last_complete_chunk(tmp_path):
    w, _, _ = write_run(tmp_path / 'runs', steps=60, flush_every=6, chunk_size=1 << 20)
    data = w.mcap_path.read_bytes()
    chunks, _ = chunks_of(w.mcap_path)
    assert len(chunks) >= 10
    ends = [e for e, _ in chunks]
    last_start = ends[-2]
    cuts = {
        'inside the last chunk': (last_start + ends[-1]) // 2,
        'inside the third chunk': (ends[1] + ends[2]) // 2,
        'just after the last chunk': ends[-1],
        'inside the summary': (ends[-1] + len(data)) // 2,
        'inside the footer': len(data) - 12,
        'inside the closing magic': len(data) - 3,
    }
    for where, cut in cuts.items():
        path = tmp_path / f'cut_{cut}.mcap'
        path.write_bytes(data[:cut])
        complete = [m for end, msgs in chunks if end <= cut for m in msgs]
        n_chunks = sum(end <= cut for end, _ in chunks)
        r = RunReader(path)
        assert r.truncated, where
        got = [(m.log_time_ns, m.payload) for m in r.messages(decode=False)]
        assert sorted(got) == sorted(complete), where
        assert [t for t, _ in got] == sorted(t for t, _ in got)
        assert any(f'{path.name} is cut off' in s for s in r.warnings), (where, r.warnings)
        if cut < len(data) - 8:
            assert any(f'recovered {len(complete)} messages from {n_chunks} complete chunks'
                       in s for s in r.warnings), (where, r.warnings)
        assert r.metadata['seed'] == {'seed': '7'}
        assert set(r.topics) <= {'/sim/gain', '/sim/states', '/sim/time', '/sim/report'}
    # A file cut before its first record, or a run directory whose file was cut.
    (tmp_path / 'tiny.mcap').write_bytes(data[:5])
    assert RunReader(tmp_path / 'tiny.mcap').truncated
    (tmp_path / 'zeros.mcap').write_bytes(data[:ends[2]] + bytes(4096))
    r = RunReader(tmp_path / 'zeros.mcap')
    assert r.truncated and r.message_count == sum(len(m) for _, m in chunks[:3])
    assert any('zeros' in s for s in r.warnings)
    (w.path / 'metadata.yaml').unlink()
    w.mcap_path.write_bytes(data[:cuts['inside the last chunk']])
    run = RunReader(w.path)
    assert run.truncated and run.series('/sim/states').values.shape[1:] == (7, 5)


def test_corrupt_files_raise_a_clear_error(tmp_path):
    w, _, _ = write_run(tmp_path / 'runs')
    data = bytearray(w.mcap_path.read_bytes())
    (tmp_path / 'text.mcap').write_text('not an mcap file at all\n')
    with pytest.raises(RunLogError, match=r'text\.mcap: corrupt MCAP file: not an MCAP'):
        RunReader(tmp_path / 'text.mcap')
    chunks, _ = chunks_of(w.mcap_path)
    flipped = bytearray(data)
    flipped[chunks[0][0] - 100] ^= 0xFF  # inside the first chunk's messages
    (tmp_path / 'flipped.mcap').write_bytes(flipped)
    with pytest.raises(RunLogError, match='CRC'):
        RunReader(tmp_path / 'flipped.mcap')
    garbage = bytearray(data)
    garbage[chunks[0][0]] = 0x00  # a record of opcode 0 in the middle of the data
    (tmp_path / 'garbage.mcap').write_bytes(garbage)
    # With its summary intact, the index still locates every chunk: nothing is lost.
    r = RunReader(tmp_path / 'garbage.mcap')
    assert r.message_count == sum(len(m) for _, m in chunks) and not r.truncated
    # Without one (the file cut off), the damaged framing is an error, with its offset.
    (tmp_path / 'garbage_cut.mcap').write_bytes(garbage[:chunks[-1][0]])
    with pytest.raises(RunCorruptError, match=r'corrupt MCAP file: invalid record \(opcode') \
            as info:
        RunReader(tmp_path / 'garbage_cut.mcap')
    assert info.value.offset == chunks[0][0]
    salvaged = RunReader(tmp_path / 'garbage_cut.mcap', salvage=True)
    assert salvaged.damage.kind == 'corrupt' and salvaged.damage.offset == chunks[0][0]
    assert salvaged.message_count == len(chunks[0][1])
    (tmp_path / 'empty_run').mkdir()
    with pytest.raises(RunLogError, match='expected one .mcap file'):
        RunReader(tmp_path / 'empty_run')
    with pytest.raises(RunLogError, match='no such run'):
        RunReader(tmp_path / 'missing')


CHILD = textwrap.dedent('''
    import sys, time
    import numpy as np
    from pc_robust_ros.runs import RunWriter
    from pc_robust_ros.runs.schema import FLOAT64_MULTIARRAY, STATE_LABELS
    w = RunWriter(sys.argv[1], 'pc', stamp='killed', flush_period_s=None,
                  chunk_size=1 << 30, metadata={'seed': {'seed': '7'}})
    w.add_topic('/sim/states', FLOAT64_MULTIARRAY, labels=STATE_LABELS)
    for k in range(40):
        w.write_matrix('/sim/states', np.full((3, 2), float(k)), log_time_ns=1000 + k)
        if k in (9, 24):
            w.flush()
            print('flushed', k + 1, flush=True)
    print('pending', flush=True)
    time.sleep(60)
''')


def test_a_sigkilled_writer_leaves_its_flushed_messages(tmp_path):
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(p for p in sys.path if p)}
    # cwd away from the repository: `python -c` puts the working directory on sys.path.
    proc = subprocess.Popen([sys.executable, '-c', CHILD, str(tmp_path)], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        deadline = time.monotonic() + 60
        while 'pending' not in lines and time.monotonic() < deadline:
            line = proc.stdout.readline().strip()
            if not line:
                break
            lines.append(line)
        assert lines == ['flushed 10', 'flushed 25', 'pending'], proc.stderr.read()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    run_dir = tmp_path / 'killed_pc'
    assert not (run_dir / 'metadata.yaml').exists()
    r = RunReader(run_dir)
    assert r.truncated
    assert any('killed_pc_0.mcap is cut off' in s and 'recovered 25 messages from 2 complete '
               'chunks' in s for s in r.warnings), r.warnings
    s = r.series('/sim/states', labels=STATE_LABELS)
    assert np.array_equal(s.values, np.arange(25.0)[:, None, None] * np.ones((25, 3, 2)))
    assert np.array_equal(s.log_time_ns, 1000 + np.arange(25))
    assert r.metadata['seed'] == {'seed': '7'}


def test_the_flush_timer_saves_an_idle_writer(tmp_path):
    w = RunWriter(tmp_path, 'pc', stamp='timer', flush_period_s=0.05)
    w.add_topic('/sim/gain', FLOAT64_MULTIARRAY, qos='latched')
    w.write_matrix('/sim/gain', np.eye(2), log_time_ns=T0)
    snapshot = tmp_path / 'snapshot.mcap'  # what a crash would leave, taken as it idles
    deadline = time.monotonic() + 10
    while True:
        shutil.copyfile(w.mcap_path, snapshot)
        r = RunReader(snapshot)
        if r.message_count or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert r.truncated and [m.topic for m in r.messages()] == ['/sim/gain']
    w.close()
    assert not [t for t in threading.enumerate() if t.name.endswith('timer_pc')]
    assert RunReader(w.path).message_count == 1


# -- failures -----------------------------------------------------------------------

def test_an_unwritable_log_dir_raises_run_log_error_naming_it(tmp_path):
    (tmp_path / 'afile').write_text('a regular file, so nothing can be made under it')
    target = tmp_path / 'afile' / 'runs'
    with pytest.raises(RunLogError) as info:
        RunWriter(target, 'pc')
    assert str(target) in str(info.value) and info.value.path == str(target)
    assert 'cannot create the log directory' in info.value.reason


def test_a_write_failure_keeps_raising_and_leaves_the_flushed_data(tmp_path, monkeypatch):
    w, _, X = write_run(tmp_path, steps=20, close=False)
    w.flush()
    flushed = w.message_count

    def disk_full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writer_module, '_write_all', disk_full)
    w.write_matrix('/sim/states', X[0], log_time_ns=T0 + 10**9)  # buffered in the chunk
    with pytest.raises(RunLogError, match='disk is full') as info:
        w.flush()
    assert info.value.path == str(w.mcap_path)
    monkeypatch.undo()  # the disk has room again; the run stays failed
    for attempt in (lambda: w.write_matrix('/sim/states', X[0]), w.flush,
                    lambda: w.add_metadata('late', {'a': 'b'})):
        with pytest.raises(RunLogError, match='failed earlier'):
            attempt()
    w.close()
    w.close()
    assert not (w.path / 'metadata.yaml').exists()
    r = RunReader(w.path)
    assert r.truncated and r.message_count == flushed


def test_writer_arguments_are_validated(tmp_path):
    with pytest.raises(ArgumentError, match='design'):
        RunWriter(tmp_path, 'p c')
    with pytest.raises(ArgumentError, match='compression'):
        RunWriter(tmp_path, 'pc', compression='gzip')
    with RunWriter(tmp_path, 'pc', stamp='v', compression='lz4') as w:
        with pytest.raises(ArgumentError, match='global ROS name'):
            w.add_topic('states', FLOAT64_MULTIARRAY)
        with pytest.raises(ArgumentError, match='type must be one of'):
            w.add_topic('/s', 'std_msgs/msg/Int32')
        with pytest.raises(ArgumentError, match='qos must be one of'):
            w.add_topic('/s', FLOAT64, qos='latchy')
        w.add_topic('/s', FLOAT64)
        w.add_topic('/s', FLOAT64)  # the same registration again is fine
        with pytest.raises(ArgumentError, match='already registered'):
            w.add_topic('/s', FLOAT64, qos='latched')
        with pytest.raises(ArgumentError, match='not registered'):
            w.write('/t', b'')
        with pytest.raises(ArgumentError, match='carries std_msgs/msg/Float64'):
            w.write_string('/s', 'x')
        with pytest.raises(ArgumentError, match='log_time_ns'):
            w.write_float64('/s', 1.0, log_time_ns=-1)
        w.write_float64('/s', 2.5, log_time_ns=5)
    r = RunReader(w.path)  # lz4 chunks read back
    assert [m.payload for m in r.messages()] == [2.5]
    with pytest.raises(RunLogError, match='closed'):
        w.write_float64('/s', 1.0)
    shutil.rmtree(w.path)
    assert not Path(w.path).exists()
