"""Run logs: reading against the mcap library's plain reader, the CDR encoder against mcap_ros2.

Prints one JSON object per figure:

- ``runs_read``: an 80 MB run (2001 steps of 1000 plants x 5 states and a Float64
  topic), read into one (steps, plants, states) array by ``RunReader.series``,
  next to mcap's plain ``iter_messages`` over the same file (bytes only, no
  decoding) and mcap_ros2's decoder. ``target_s`` is the hand-written reader this
  package had until it moved to the library (commit cc0c571), measured on this
  machine on the same file, alternating with the new reader 15 times: best 0.128 s
  against 0.109 s (medians 0.151 and 0.141). Reading must be at least as fast.
- ``cdr_encode``: ``encode_matrix`` against mcap_ros2's serialiser for one
  Float64MultiArray of S x 5 (the bytes are identical); the hand-written encoder is
  kept because this ratio earns it its place.
- ``reindex``: ``pc-robust reindex`` of the same run cut at 70 %.
"""

import json
import os
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from pc_robust_ros.runs import RunReader, RunWriter
from pc_robust_ros.runs.cdr import encode_matrix
from pc_robust_ros.runs.reindex import reindex
from pc_robust_ros.runs.schema import FLOAT64, FLOAT64_MULTIARRAY, MESSAGE_TYPES, STATE_LABELS

STEPS, PLANTS, N = 2001, 1000, 5
#: The hand-written MCAP reader of commit cc0c571 on the same file, best of 15 (measured once).
HANDWRITTEN_READ_S = 0.128


def emit(**kw):
    print(json.dumps(kw), flush=True)


def best(fn, repeats=5):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def write_run(log_dir, x):
    with RunWriter(log_dir, 'bench', flush_period_s=None) as w:
        w.add_topic('/sim/states', FLOAT64_MULTIARRAY, labels=STATE_LABELS)
        w.add_topic('/sim/time', FLOAT64)
        for k in range(x.shape[0]):
            w.write_matrix('/sim/states', x[k], log_time_ns=10**18 + 10**7 * k)
            w.write_float64('/sim/time', 0.01 * k, log_time_ns=10**18 + 10**7 * k)
    return w


def main():
    x = np.random.default_rng(0).standard_normal((STEPS, PLANTS, N))
    with tempfile.TemporaryDirectory(prefix='bench_runs_') as tmp:
        w = write_run(tmp, x)
        size = os.path.getsize(w.mcap_path)
        ours_s, values = best(lambda: RunReader(w.path).series('/sim/states', STATE_LABELS).values,
                              repeats=15)

        def plain():
            with open(w.mcap_path, 'rb') as f:
                return sum(len(m.data) for _, _, m in make_reader(f).iter_messages())

        def decoded():
            with open(w.mcap_path, 'rb') as f:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                return sum(1 for _ in reader.iter_decoded_messages(topics=['/sim/states']))

        plain_s, _ = best(plain)
        decoded_s, _ = best(decoded, repeats=1)
        emit(bench='runs_read', file_MB=round(size / 1e6, 1), messages=2 * STEPS,
             ours_s=round(ours_s, 4), ours_MB_per_s=round(size / ours_s / 1e6),
             library_plain_iter_messages_s=round(plain_s, 4),
             library_mcap_ros2_decoded_s=round(decoded_s, 3),
             target_s=HANDWRITTEN_READ_S, meets_target=ours_s <= HANDWRITTEN_READ_S,
             exact=bool(np.array_equal(values, x)),
             note='ours = the mcap seeking reader plus a numpy decode into one array; '
                  'plain = bytes only, no decoding')

        # The same run cut at 70 %, made complete again.
        cut_dir = Path(tmp) / 'cut'
        cut_dir.mkdir()
        data = w.mcap_path.read_bytes()
        (cut_dir / w.mcap_path.name).write_bytes(data[:int(0.7 * len(data))])
        t0 = time.perf_counter()
        r = reindex(cut_dir)
        emit(bench='reindex', file_MB=round(size / 1e6, 1), cut_at=0.7, action=r.action,
             messages=r.messages, chunks=r.chunks, wall_s=round(time.perf_counter() - t0, 3))

    t = MESSAGE_TYPES[FLOAT64_MULTIARRAY]
    serialize = serialize_dynamic(t.name, t.definition)[t.name]
    for S in (5, 200, 1000):
        M = np.random.default_rng(S).standard_normal((S, N))

        def library(M=M, S=S):
            ns = SimpleNamespace
            dims = [ns(label='samples', size=S, stride=S * N), ns(label='states', size=N, stride=N)]
            return serialize(ns(layout=ns(dim=dims, data_offset=0), data=M.ravel().tolist()))

        same = encode_matrix(M, STATE_LABELS) == library()
        ours = best(lambda M=M: [encode_matrix(M, STATE_LABELS) for _ in range(200)])[0] / 200
        lib = best(lambda: [library() for _ in range(20)])[0] / 20
        emit(bench='cdr_encode', message='Float64MultiArray', plants=S,
             ours_us=round(ours * 1e6, 2), mcap_ros2_us=round(lib * 1e6, 1),
             ratio=round(lib / ours, 1), identical_bytes=same)


if __name__ == '__main__':
    main()
