"""make demo's job, end to end: four design nodes and two simulators over ROS 2, compared."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.slow  # over 5 s
def test_demo_end_to_end(tmp_path):
    runs = tmp_path / 'runs'
    exe = Path(sys.prefix) / 'bin' / 'pc-robust'
    r = subprocess.run([str(exe), 'demo', '--runs', str(runs)], capture_output=True, text=True,
                       timeout=300, env=os.environ.copy(), cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = r.stdout
    for name in ('pc_synthesis', 'mc_synthesis', 'wc_synthesis'):
        assert f'{name}   ok  optimal' in out
    assert 'pcd_synthesis  ok  optimal' in out and 'sample time 0.4 s' in out
    logged = sorted(p.name for p in runs.glob('*') if (p / 'metadata.yaml').exists())
    assert len(logged) == 5
    for design in ('_pc_order5', '_mc_S200_seed0', '_worst_case', '_pc_order5_sampled_T0.4',
                   '_pc_order5_T0.4'):
        assert sum(n.endswith(design) for n in logged) == 1, logged
    (compare_dir,) = runs.glob('compare_*')
    summary = json.loads((compare_dir / 'compare.json').read_text())
    designs = {d['label']: d for d in summary['designs']}
    assert set(designs) == {'PC order 5', 'MC S=200 seed 0', 'worst case',
                            'PC order 5 sampled', 'PC order 5 T=0.4 s'}
    # The comparison the demo is for: at T = 0.4 s the continuous PC gain, sampled,
    # destabilises every plant; the discrete design keeps every one stable.
    for label, d in designs.items():
        assert d['stability']['stable_fraction'] == (0.0 if label == 'PC order 5 sampled'
                                                     else 1.0), label
    assert 'Controllers (each gain as it ran' in out
    assert (compare_dir / 'report.md').exists() and (compare_dir / 'mean_square.png').exists()
    assert 'report:' in out and 'demo finished' in out
