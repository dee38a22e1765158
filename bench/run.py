"""Run every benchmark under bench/ and print their JSON figures, one per line.

Each ``bench_*.py`` prints JSON objects (one per line) on stdout; this runner
passes them through in order and adds one line per script with its wall time.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ORDER = ['bench_synthesis.py', 'bench_coupled.py', 'bench_discrete.py', 'bench_coverage.py',
         'bench_scale.py', 'bench_service.py', 'bench_simulation.py', 'bench_runs.py',
         'bench_figure.py']


def main() -> int:
    scripts = sorted(HERE.glob('bench_*.py'), key=lambda p: (
        ORDER.index(p.name) if p.name in ORDER else len(ORDER), p.name))
    failed = 0
    for script in scripts:
        t0 = time.perf_counter()
        # From bench/, so that the installed package is imported, not the source tree.
        r = subprocess.run([sys.executable, str(script)], cwd=HERE, capture_output=True,
                           text=True)
        for line in r.stdout.splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                print(json.dumps(json.loads(line)), flush=True)
            except json.JSONDecodeError:
                print(json.dumps({'bench': script.stem, 'output': line}), flush=True)
        status = {'bench': script.stem, 'exit_code': r.returncode,
                  'wall_time_s': round(time.perf_counter() - t0, 2)}
        if r.returncode != 0:
            failed += 1
            status['stderr_tail'] = r.stderr.strip().splitlines()[-5:]
        print(json.dumps(status), flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
