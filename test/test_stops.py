"""Clean stops, as a terminal makes them: a signal to the whole process group.

A Ctrl-C in a terminal sends SIGINT to every process of the foreground job: the node
and its solve worker alike (``ros2 launch`` forwards it to each node as well). Each
stop must print no traceback and no stray line, and exit 0.
"""

from __future__ import annotations

import os
import signal

import pytest
from rosutil import BIN, process_group, wait_for_text, wait_until

pytestmark = pytest.mark.ros

#: What a clean stop never prints.
NOISE = ('Traceback', 'Process SpawnProcess', 'Exception ignored', 'KeyboardInterrupt',
         'Failed to publish log message to rosout', 'terminate called')


def quiet(log):
    text = log.read_text(errors='replace')
    return [line for line in text.splitlines() if any(n in line for n in NOISE)], text


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['int', 'term'])
@pytest.mark.parametrize('executable', ['synthesis_node', 'f16_sim_node'])
def test_a_signal_to_the_process_group_stops_a_node_quietly(executable, sig, f16_yaml,
                                                            tmp_path):
    # 0.2 s after ready: the synthesis node's solve worker is still importing, which is
    # where a SIGINT to the group printed "Process SpawnProcess-1:" and a traceback.
    log = tmp_path / 'node.log'
    with process_group(BIN / executable, '--ros-args', '--params-file', f16_yaml, '-p',
                       f'f16_sim:log_dir:={tmp_path / "runs"}', log=log) as proc:
        assert wait_for_text(log, 'ready:', 60, proc), log.read_text()
        os.killpg(proc.pid, sig)
        assert proc.wait(timeout=30) == 0, log.read_text()
    noise, text = quiet(log)
    assert noise == [], text


def test_ctrl_c_during_a_solve_and_a_run_stops_both_quietly(f16_yaml, tmp_path):
    # Both nodes in one group, as `ros2 launch` runs them: a solve in the worker and a
    # run being simulated and logged when the Ctrl-C comes.
    runs = tmp_path / 'runs'
    sim_log, syn_log = tmp_path / 'sim.log', tmp_path / 'syn.log'
    sim = ['-p', f'log_dir:={runs}', '-p', 'real_time_factor:=2.0', '-p', 'samples:=50',
           '-p', "gain_topics:=['/pc_synthesis/gain']"]
    with process_group(BIN / 'f16_sim_node', '--ros-args', '--params-file', f16_yaml, *sim,
                       log=sim_log) as sim_proc, \
            process_group(BIN / 'synthesis_node', '--ros-args', '--params-file', f16_yaml,
                          '-p', 'synthesize_on_start:=true', log=syn_log) as syn_proc:
        assert wait_for_text(sim_log, 'ready:', 60, sim_proc), sim_log.read_text()
        assert wait_for_text(syn_log, 'synthesis on start: optimal', 120, syn_proc), \
            syn_log.read_text()
        # The run has started (10 simulated s at 2x real time: 5 s of wall time).
        assert wait_until(lambda: runs.is_dir() and any(runs.iterdir()), 60), \
            sim_log.read_text()
        os.killpg(sim_proc.pid, signal.SIGINT)
        os.killpg(syn_proc.pid, signal.SIGINT)
        assert sim_proc.wait(timeout=30) == 0, sim_log.read_text()
        assert syn_proc.wait(timeout=30) == 0, syn_log.read_text()
    for log in (sim_log, syn_log):
        noise, text = quiet(log)
        assert noise == [], text
    # The cut run was finished: its log closes with the run-done line and metadata.
    assert 'run ' in sim_log.read_text() and 'logged to' in sim_log.read_text()
    (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
    assert (run_dir / 'metadata.yaml').is_file()


@pytest.mark.slow  # over 5 s
def test_ctrl_c_right_at_ready_never_prints_noise(f16_yaml, tmp_path):
    # The window where the worker starts: SIGINT 0-0.1 s after ready printed
    # "Exception ignored ... OSError: [Errno 9] Bad file descriptor" in 3 of 16 runs.
    import time

    for i, delay in enumerate((0.0, 0.05, 0.1)):
        log = tmp_path / f'node{i}.log'
        with process_group(BIN / 'synthesis_node', '--ros-args', '--params-file', f16_yaml,
                           log=log) as proc:
            assert wait_for_text(log, 'ready:', 60, proc), log.read_text()
            time.sleep(delay)  # the race under test is a time offset
            os.killpg(proc.pid, signal.SIGINT)
            assert proc.wait(timeout=30) == 0, log.read_text()
        noise, text = quiet(log)
        assert noise == [], text


def test_a_simulator_with_max_runs_exits_by_itself_after_its_runs(f16_yaml, tmp_path):
    # What the demo launch waits for (OnProcessExit), instead of a timer.
    runs = tmp_path / 'runs'
    sim_log, syn_log = tmp_path / 'sim.log', tmp_path / 'syn.log'
    sim = ['-p', f'log_dir:={runs}', '-p', 'real_time_factor:=0.0', '-p', 'samples:=20',
           '-p', 'duration:=1.0', '-p', 'max_runs:=1', '-p',
           "gain_topics:=['/pc_synthesis/gain']"]
    with process_group(BIN / 'f16_sim_node', '--ros-args', '--params-file', f16_yaml, *sim,
                       log=sim_log) as sim_proc, \
            process_group(BIN / 'synthesis_node', '--ros-args', '--params-file', f16_yaml,
                          '-p', 'synthesize_on_start:=true', log=syn_log) as syn_proc:
        assert sim_proc.wait(timeout=120) == 0, sim_log.read_text()
        os.killpg(syn_proc.pid, signal.SIGINT)
        assert syn_proc.wait(timeout=30) == 0
    text = sim_log.read_text()
    assert 'max_runs: 1 runs done, exiting' in text, text
    noise, _ = quiet(sim_log)
    assert noise == []
    (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
    assert (run_dir / 'metadata.yaml').is_file()


_SCS_CTRL_C = """
import os, signal, sys, threading, time
import cvxpy.reductions.solvers.conic_solvers.scs_conif as scs_conif
solve = scs_conif.SCS.solve_via_data

def ctrl_c_during_the_solve(self, *args, **kwargs):
    # A Ctrl-C once SCS runs (it takes 7.6 s here): SCS takes SIGINT itself.
    threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()
    print('solving', flush=True)
    return solve(self, *args, **kwargs)

scs_conif.SCS.solve_via_data = ctrl_c_during_the_solve
from pc_robust_ros.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_during_an_scs_solve_stops_the_command(tmp_path):
    # SCS answered "Failure:interrupted", cvxpy made it a solver error, and the design
    # went on for minutes.
    import subprocess
    import sys
    import time

    t0 = time.monotonic()
    r = subprocess.run([sys.executable, '-c', _SCS_CTRL_C, 'synthesize', '--method', 'mc',
                        '--samples', '60', '--no-reduce', '--solver', 'cvxpy:SCS',
                        '--no-worst-case-reference'], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 130, (r.returncode, r.stdout, r.stderr)
    assert r.stdout.startswith('solving') and 'status' not in r.stdout, r.stdout
    assert 'Traceback' not in r.stderr, r.stderr
    assert time.monotonic() - t0 < 30
