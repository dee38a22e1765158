"""``pc-robust demo``: the main job, end to end, on the embedded F-16 model.

1. start ``pc_synthesis`` (PC, order 5), ``mc_synthesis`` (MC, S = 200, seed 0),
   ``wc_synthesis`` (worst case), ``pcd_synthesis`` (discrete-time PC for a
   controller sampled every 0.4 s), ``f16_sim`` and ``f16_sim_zoh`` (the same
   plants under sampled control at 0.4 s) as ROS 2 processes on loopback;
2. call the four ``~/synthesize`` services over ROS;
3. let the simulators log one run per design under ``runs/``: the three
   continuous designs, then the continuous PC gain sampled at 0.4 s next to the
   discrete design;
4. compare the runs (``pc-robust compare``) and print the table and the paths
   of the report and plots;
5. shut everything down cleanly, also on Ctrl-C.

``launch/f16_demo_launch.py`` starts the same nodes on a full ROS install.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from pc_robust_ros.core.errors import PcRobustError

from .common import params_arg, params_file

__all__ = ['DESIGNS', 'DemoError', 'run_demo', 'add_arguments', 'run']

#: The synthesis nodes of the demo, as in config/nodes.yaml.
DESIGNS = ('pc_synthesis', 'mc_synthesis', 'wc_synthesis', 'pcd_synthesis')
_SIM = 'f16_sim'
#: The simulator of sampled control (controller_sample_time 0.4 s) and its runs.
_SIM_ZOH = 'f16_sim_zoh'
#: Runs of the demo: one per continuous design, two under sampled control.
_RUNS = 5


class DemoError(PcRobustError, RuntimeError):
    """A step of the demo that failed: a node exited, a service or a run did not come."""


def _environment() -> dict[str, str]:
    """Return the environment of the demo: its own ROS domain, loopback only."""
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env.setdefault('MPLBACKEND', 'Agg')
    return env


class _Processes:
    """The node processes of the demo; stopped with SIGINT (then SIGKILL) on exit."""

    def __init__(self, log_dir: Path, env: dict[str, str]) -> None:
        self.log_dir = log_dir
        self.env = env
        self.procs: list[tuple[str, subprocess.Popen[bytes], Any]] = []

    def start(self, name: str, executable: str, args: list[str]) -> None:
        log = open(self.log_dir / f'{name}.log', 'wb')  # noqa: SIM115 - closed in stop()
        exe = str(Path(sys.prefix) / 'bin' / executable)
        proc = subprocess.Popen([exe, *args], stdout=log, stderr=subprocess.STDOUT,
                                env=self.env, start_new_session=True)
        self.procs.append((name, proc, log))

    def check(self) -> None:
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                text = (self.log_dir / f'{name}.log').read_text(errors='replace')[-2000:]
                raise DemoError(f'{name} exited with code {proc.returncode}:\n{text}')

    def stop(self) -> list[tuple[str, int | None]]:
        codes = []
        for _, proc, _ in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for name, proc, log in self.procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()
            codes.append((name, proc.returncode))
        self.procs = []
        return codes


def _new_runs(runs_dir: Path, before: set[str]) -> list[Path]:
    """Return the runs finished since the start: PC, MC, worst case, then sampled control."""
    def rank(p: Path) -> tuple[int, str]:
        # Continuous runs first (PC, MC, worst case), then the sampled-control pair.
        if '_sampled_T' in p.name:
            return 3, p.name
        if '_T' in p.name.split('_pc_order')[-1]:
            return 4, p.name
        kinds = ('_pc_order', '_mc_S', '_worst_case')
        return next((i for i, k in enumerate(kinds) if k in p.name), 5), p.name

    return sorted((p for p in runs_dir.glob('*') if p.is_dir() and p.name not in before
                   and (p / 'metadata.yaml').exists()), key=rank)


def run_demo(params_file: Path, runs_dir: Path = Path('runs'), timeout_s: float = 150.0,
             settings_file: Path | None = None) -> int:
    """Run the demo; return the exit code (0 on success).

    The nodes load the model file, then the package's node settings (``nodes.yaml``),
    as the launch files do.
    """
    from pc_robust_ros.params import default_settings_file, load_model

    settings_file = settings_file or default_settings_file()
    files = ['--params-file', str(params_file), '--params-file', str(settings_file)]

    t_start = time.monotonic()
    runs_dir = runs_dir.resolve()
    runs_dir.mkdir(parents=True, exist_ok=True)
    model = load_model(params_file)
    env = _environment()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'AMENT_PREFIX_PATH')})
    stamp = time.strftime('%Y_%m_%d-%H_%M_%S')
    work = runs_dir / f'demo_{stamp}'
    work.mkdir(parents=True, exist_ok=True)
    _announce(model, params_file, env, work)
    before = {p.name for p in runs_dir.glob('*')}
    procs = _Processes(work, env)
    import rclpy

    rclpy.init()
    node = rclpy.create_node('pc_robust_demo')
    try:
        _start_nodes(procs, files, runs_dir)
        gains = _synthesize_over_ros(node, procs)
        _print_gains(node, gains, model)
        print(f'{_SIM}: simulating the sample plants under each continuous gain; {_SIM_ZOH}: '
              'the PC gains under sampled control at 0.4 s (zero-order hold), the '
              f'continuous one and the discrete one; logging to {runs_dir}')
        runs = _wait_for_runs(node, procs, runs_dir, before, t_start + timeout_s)
        for r in runs:
            print(f'  {r}')
    except KeyboardInterrupt:
        print('interrupted: stopping the nodes', file=sys.stderr)
        procs.stop()
        return 130
    except DemoError as exc:
        print(f'pc-robust demo: error: {exc}', file=sys.stderr)
        procs.stop()
        return 1
    except BaseException:
        procs.stop()  # an unexpected error: it surfaces, and the nodes do not outlive it
        raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    codes = procs.stop()
    bad = [(n, c) for n, c in codes if c not in (0, -signal.SIGINT)]
    if bad:
        print(f'pc-robust demo: warning: nodes exited with {bad}', file=sys.stderr)
    print('== comparison of the logged runs (pc-robust compare) ==')
    rc = _compare(runs, runs_dir / f'compare_{stamp}')
    print(f'demo finished in {time.monotonic() - t_start:.0f} s')
    return rc


def _announce(model: Any, params_file: Path, env: dict[str, str], work: Path) -> None:
    """Print the model the demo runs on and where the nodes log."""
    print(f'== pc-robust demo: {model.source.get("model.description") or "model"} '
          f'({params_file}, model {model.hash}) ==')
    print(f'   {model.n} states, {model.m} inputs, random parameters: '
          + ', '.join(f'{p.name} ~ {p.density.spec()}' for p in model.parameters))
    print(f'starting {", ".join(DESIGNS)} and {_SIM} on ROS domain {env["ROS_DOMAIN_ID"]} '
          f'(loopback); node logs in {work}')


def _start_nodes(procs: _Processes, files: list[str], runs_dir: Path) -> None:
    """Start the synthesis nodes, and the simulators as fast as they can run."""
    for name in DESIGNS:
        procs.start(name, 'synthesis_node', ['--ros-args', *files, '-r', f'__node:={name}'])
    # As fast as it can (a node's default is real time, for ros2 topic hz and echo).
    for sim in (_SIM, _SIM_ZOH):
        procs.start(sim, 'f16_sim_node', ['--ros-args', *files, '-r', f'__node:={sim}',
                                          '-p', f'{sim}:log_dir:={runs_dir}', '-p',
                                          f'{sim}:real_time_factor:=0.0'])


def _synthesize_over_ros(node: Any, procs: _Processes) -> dict[str, Any]:
    """Call every ``~/synthesize`` service and print the answers; return the gains heard.

    Raises DemoError when a service does not appear or answer in time, or refuses.
    """
    import rclpy
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from pc_robust_ros.nodes.messages import LATCHED

    clients = {name: node.create_client(Trigger, f'/{name}/synthesize') for name in DESIGNS}
    gains: dict[str, Any] = {}
    for name in DESIGNS:
        node.create_subscription(Float64MultiArray, f'/{name}/gain',
                                 lambda msg, n=name: gains.__setitem__(n, msg), LATCHED)
    for name, cli in clients.items():
        end = time.monotonic() + 60
        while not cli.wait_for_service(timeout_sec=0.5):
            procs.check()
            if time.monotonic() > end:
                raise DemoError(f'/{name}/synthesize did not appear within 60 s')
    time.sleep(1.0)  # let the simulator's subscriptions match the gain topics
    print('synthesis over ROS (std_srvs/Trigger on ~/synthesize):')
    for name, cli in clients.items():
        fut = cli.call_async(Trigger.Request())
        end = time.monotonic() + 120
        while not fut.done():
            rclpy.spin_once(node, timeout_sec=0.1)
            procs.check()
            if time.monotonic() > end:
                raise DemoError(f'/{name}/synthesize did not answer within 120 s')
        res = fut.result()
        print(f'  {name:14s} {"ok " if res.success else "FAILED"} {res.message}')
        if not res.success:
            raise DemoError(f'{name} refused to synthesize: {res.message}')
    return gains


def _print_gains(node: Any, gains: dict[str, Any], model: Any) -> None:
    """Wait briefly for every latched gain, and print them as received over ROS."""
    import rclpy

    from pc_robust_ros.nodes.messages import msg_to_matrix

    end = time.monotonic() + 10
    while len(gains) < len(DESIGNS) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    print('gains received over ROS on ~/gain (Float64MultiArray, latched), rows '
          f'{", ".join(model.inputs)}, columns {", ".join(model.states)}:')
    for name in DESIGNS:
        if name in gains:
            K = msg_to_matrix(gains[name], shape=(model.m, model.n))
            rows = ' ; '.join(' '.join(f'{v:10.4g}' for v in row) for row in K)
            print(f'  {name:14s} {rows}')


def _wait_for_runs(node: Any, procs: _Processes, runs_dir: Path, before: set[str],
                   end: float) -> list[Path]:
    """Return the demo's runs once the simulators have logged all of them.

    Raises DemoError when a node exits, or when they are not all logged by ``end``.
    """
    import rclpy

    runs: list[Path] = []
    while len(runs) < _RUNS:
        procs.check()
        if time.monotonic() > end:
            raise DemoError(f'only {len(runs)} of {_RUNS} runs were logged in time')
        rclpy.spin_once(node, timeout_sec=0.2)
        runs = _new_runs(runs_dir, before)
    return runs


def _compare(runs: list[Path], out: Path) -> int:
    from . import compare

    parser = argparse.ArgumentParser()
    compare.add_arguments(parser)
    args = parser.parse_args([*map(str, runs), '--out', str(out)])
    return int(compare.run(args))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust demo``."""
    params_arg(p, node=None)
    p.add_argument('--runs', type=Path, default=Path('runs'),
                   help='directory of the run logs and the comparison (default: runs)')
    p.add_argument('--timeout', type=float, default=150.0,
                   help='seconds allowed for the whole demo (default 150)')


def run(args: argparse.Namespace) -> int:
    """Run the main job on the embedded F-16 default: ROS nodes, runs, comparison."""
    return run_demo(params_file(args).resolve(), args.runs, args.timeout)
