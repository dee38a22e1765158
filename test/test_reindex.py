"""pc-robust reindex: cut-off runs made complete, read by rosbags, mcap's reader and ours."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from test_runlog import chunks_of, write_run

from pc_robust_ros.runs import RunLogError, RunReader
from pc_robust_ros.runs.reader import RunCorruptError
from pc_robust_ros.runs.reindex import ORIGINAL_SUFFIX, reindex

PC_ROBUST = str(Path(sys.prefix) / 'bin' / 'pc-robust')


def cut_run(tmp_path, fraction=None, cut=None, **kw):
    """A run of write_run whose file is cut (and its metadata.yaml lost, as after a kill)."""
    w, K, X = write_run(tmp_path / 'runs', steps=60, flush_every=6, chunk_size=1 << 20, **kw)
    data = w.mcap_path.read_bytes()
    chunks, _ = chunks_of(w.mcap_path)
    cut = int(fraction * len(data)) if cut is None else cut
    w.mcap_path.write_bytes(data[:cut])
    (w.path / 'metadata.yaml').unlink()
    recoverable = [m for end, msgs in chunks if end <= cut for m in msgs]
    return w, recoverable, data


def seeking_messages(path):
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = sum(1 for _ in reader.iter_decoded_messages())
        f.seek(0)
        return sorted((m.log_time, bytes(m.data)) for _, _, m in make_reader(f).iter_messages()), \
            decoded


def rosbags_messages(run_dir):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with Reader(run_dir) as reader:
        for conn, t, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            out.append((t, bytes(raw)))
    return sorted(out)


@pytest.mark.parametrize('fraction', [0.02, 0.1, 0.45, 0.999])
def test_a_cut_off_run_becomes_complete(tmp_path, fraction):
    w, recoverable, data = cut_run(tmp_path, fraction)
    size = w.mcap_path.stat().st_size
    before = RunReader(w.path)
    assert before.truncated and before.message_count == len(recoverable)
    assert any(f'pc-robust reindex {w.path}' in s for s in before.warnings)
    r = reindex(w.path)
    assert r.action == 'rebuilt' and r.messages == len(recoverable)
    assert r.original == w.mcap_path.with_name(w.mcap_path.name + ORIGINAL_SUFFIX)
    assert r.original.read_bytes() == data[:size]  # the original bytes are kept
    # The mcap seeking reader, rosbags and this package all read every recovered message.
    seek, decoded = seeking_messages(w.mcap_path)
    assert seek == sorted(recoverable) and decoded == len(recoverable)
    assert rosbags_messages(w.path) == sorted(recoverable)
    after = RunReader(w.path)
    assert not after.truncated and after.message_count == len(recoverable)
    assert [n.kind for n in after.notes] == ['reindexed']
    assert after.warnings[0].startswith('reindexed: ')
    assert after.metadata['seed'] == {'seed': '7'} and after.metadata['model']['hash'] == 'abc'
    info = yaml.safe_load((w.path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == len(recoverable)
    assert info['starting_time']['nanoseconds_since_epoch'] == min(
        (t for t, _ in recoverable), default=0)
    got = {t['topic_metadata']['name']: t['message_count'] for t in
           info['topics_with_message_count']}
    assert got == {t.name: t.count for t in after.topics.values()}
    # Latched topics keep their QoS, so that ros2 bag play re-offers them latched.
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           for t in info['topics_with_message_count']}
    assert not recoverable or qos['/sim/gain']['durability'] == 'transient_local'
    # A second run changes nothing.
    mtime = w.mcap_path.stat().st_mtime_ns
    again = reindex(w.path)
    assert again.action == 'complete' and w.mcap_path.stat().st_mtime_ns == mtime


def test_the_cli_reindexes_and_a_second_run_is_a_no_op(tmp_path):
    w, recoverable, _ = cut_run(tmp_path, 0.5)
    r = subprocess.run([PC_ROBUST, 'reindex', str(w.path), '--json'], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc['action'] == 'rebuilt' and doc['messages'] == len(recoverable)
    r = subprocess.run([PC_ROBUST, 'reindex', str(w.path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and 'already complete' in r.stdout and 'nothing to do' in r.stdout


def test_discard_original_and_a_complete_run_without_metadata(tmp_path):
    w, recoverable, _ = cut_run(tmp_path, 0.7)
    r = reindex(w.path, keep_original=False)
    assert r.original is None and [p.name for p in w.path.iterdir()] != []
    assert sorted(p.name for p in w.path.iterdir()) == sorted(
        [w.mcap_path.name, 'metadata.yaml'])
    # A complete file whose metadata.yaml is lost: only metadata.yaml is written.
    w2, _, _ = write_run(tmp_path / 'other')
    (w2.path / 'metadata.yaml').unlink()
    data = w2.mcap_path.read_bytes()
    r = reindex(w2.path)
    assert r.action == 'metadata' and w2.mcap_path.read_bytes() == data
    assert (w2.path / 'metadata.yaml').is_file()
    assert reindex(w2.path).action == 'complete'


def test_a_corrupt_file_is_refused_unless_salvaged(tmp_path):
    w, _, data = cut_run(tmp_path, 0.8)
    chunks, _ = chunks_of_bytes(data, tmp_path)
    bad = bytearray(w.mcap_path.read_bytes())
    bad[chunks[1][0] - 50] ^= 0xFF  # inside the second chunk, with chunks after it
    w.mcap_path.write_bytes(bad)
    before = bytes(bad)
    with pytest.raises(RunCorruptError, match='CRC'):
        reindex(w.path)
    assert w.mcap_path.read_bytes() == before  # nothing changed
    assert not (w.path / 'metadata.yaml').exists()
    r = reindex(w.path, salvage=True)
    assert r.action == 'rebuilt' and r.messages == len(chunks[0][1])
    assert RunReader(w.path).message_count == len(chunks[0][1])


def chunks_of_bytes(data, tmp_path):
    p = tmp_path / 'whole.mcap'
    p.write_bytes(data)
    return chunks_of(p)


def test_errors(tmp_path):
    with pytest.raises(RunLogError, match='no such run'):
        reindex(tmp_path / 'missing')
    w, _, _ = cut_run(tmp_path, 0.5)
    shutil.copy(w.mcap_path, w.mcap_path.with_name(w.mcap_path.name + ORIGINAL_SUFFIX))
    with pytest.raises(RunLogError, match='exists already'):
        reindex(w.path)
    r = subprocess.run([PC_ROBUST, 'reindex', str(tmp_path / 'missing')], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert 'no such run directory' in r.stderr


def test_compare_says_only_reindexed(tmp_path, f16):
    from test_compare import write_sim_run

    from pc_robust_ros.analysis import compare
    from pc_robust_ros.core import synthesize
    from pc_robust_ros.core.draws import draw_deltas, draw_initial_states

    rng = np.random.default_rng(3)
    deltas = draw_deltas(rng, f16, 50)
    x0 = draw_initial_states(rng, 50, f16.n, 'random')
    pc = synthesize(f16, 'pc', order=3)
    run_dir, _ = write_sim_run(tmp_path, f16, pc.K, deltas, x0, report=pc.to_dict(),
                               chunk_size=16 * 1024)
    mcap = next(run_dir.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(0.6 * len(data))])
    (run_dir / 'metadata.yaml').unlink()
    cut = compare([run_dir]).designs[0]
    assert any('pc-robust reindex' in w for w in cut.warnings)
    reindex(run_dir)
    d = compare([run_dir]).designs[0]
    assert len(d.warnings) == 1 and d.warnings[0].startswith('reindexed: '), d.warnings
    assert 'steps read' in d.warnings[0]
    assert d.data.steps_read == cut.data.steps_read > 0
