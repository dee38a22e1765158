"""Helpers for tests that talk to nodes over ROS 2: clients, waits, subprocesses."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter, parameter_value_to_python
from std_srvs.srv import Trigger

BIN = Path(sys.prefix) / 'bin'


def spin_until(node, predicate, timeout=10.0, executor=None):
    """Spin ``node`` until ``predicate()`` is true; return whether it became true."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if executor is not None:
            executor.spin_once(timeout_sec=0.05)
        else:
            rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def wait_until(predicate, timeout=20.0):
    """Poll ``predicate()`` until it is true or ``timeout`` passes; return its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


#: Seconds without an answer after which an idempotent request is sent again.
RESEND_S = 3.0


def call(node, client, request, timeout=60.0, executor=None, resend=False, final=None):
    """Call a service and wait for the answer (None on timeout).

    With ``resend`` (idempotent services only: the parameter services) the request is
    sent again every ``RESEND_S`` seconds without an answer. The first call to a
    service just discovered can go unanswered: ``wait_for_service`` returns before the
    server's reply writer has matched the client, and Fast DDS drops the reply
    ("failed to send response (timeout)"). Measured: 3 of 90 first calls with 30 s
    timeouts under load, and 2 of 8 runs of test_node_configuration.py, with Fast DDS's
    shared-memory transport and with UDPv4 alone.

    ``final(result)`` False marks an answer to pass over while other requests are still
    unanswered (the last answer is returned all the same).
    """
    assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not available'
    end = time.monotonic() + timeout
    futures = [client.call_async(request)]

    def answer():
        done = [f.result() for f in futures if f.done()]
        taken = [r for r in done if final is None or final(r)]
        if taken:
            return taken[0]
        return done[-1] if done and len(done) == len(futures) else None

    while time.monotonic() < end:
        wait = min(RESEND_S if resend else timeout, end - time.monotonic())
        if spin_until(node, lambda: answer() is not None, wait, executor):
            return answer()
        if resend:
            futures.append(client.call_async(request))
    return None


def trigger(node, service, timeout=60.0, executor=None):
    """Call a std_srvs/Trigger service (``~/synthesize``), sending again when unanswered.

    A request to a service just discovered can be lost as its reply can (see
    :func:`call`; seen in a stress run: the node's log showed no call within 60 s).
    Sending ``~/synthesize`` again is safe: a second call solves the same parameters
    again, or, while the first one runs, is answered busy, an answer passed over here
    while an earlier request may still answer.
    """
    return call(node, node.create_client(Trigger, service), Trigger.Request(), timeout, executor,
                resend=True, final=lambda r: not r.message.startswith('busy:'))


def set_parameters(node, target, values: dict, atomic=False, timeout=30.0):
    """Set parameters of ``target`` through its parameter service; return the results."""
    kind, suffix = ((SetParametersAtomically, 'set_parameters_atomically') if atomic
                    else (SetParameters, 'set_parameters'))
    cli = node.create_client(kind, f'{target}/{suffix}')
    req = kind.Request()
    req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    res = call(node, cli, req, timeout, resend=True)
    return [res.result] if atomic else list(res.results)


def get_parameters(node, target, names, timeout=30.0):
    """Return the values of parameters of ``target``."""
    cli = node.create_client(GetParameters, f'{target}/get_parameters')
    req = GetParameters.Request(names=list(names))
    res = call(node, cli, req, timeout, resend=True)
    return [parameter_value_to_python(v) for v in res.values]


@contextmanager
def running(executable, *args, log_dir: Path, env=None):
    """Run an installed executable as a subprocess; stop it with SIGINT at the end."""
    # Unbuffered logs, so that a test can read a node's log file as it runs.
    env = {**os.environ, 'RCUTILS_LOGGING_BUFFERED_STREAM': '0', 'PYTHONUNBUFFERED': '1',
           **(env or {})}
    out = open(log_dir / f'{executable}.log', 'w')  # noqa: SIM115 - closed below
    proc = subprocess.Popen([str(BIN / executable), *args], stdout=out,
                            stderr=subprocess.STDOUT, env=env)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            hung = stop(proc, log_dir / f'{executable}.log')
            if hung:
                warnings.warn(hung, stacklevel=1)
        out.close()


def stop(proc, log: Path | None, timeout=20.0) -> str | None:
    """Wait for a process sent SIGINT; kill it after ``timeout`` s and say what it was doing.

    Returns None when it stopped, else a message with the stacks that SIGUSR1 made
    it print (``run_node`` registers faulthandler) into ``log``.
    """
    try:
        proc.wait(timeout=timeout)
        return None
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(2.0)
        native = ''
        if shutil.which('gdb'):  # the middleware's threads, which faulthandler cannot see
            r = subprocess.run(['gdb', '-p', str(proc.pid), '-batch', '-ex',
                                'thread apply all bt 25'], capture_output=True, text=True,
                               timeout=120, check=False)
            native = '\nnative stacks:\n' + r.stdout[-30000:]
        proc.kill()
        proc.wait()
    tail = log.read_text(errors='replace')[-8000:] if log is not None and log.exists() else ''
    return f'{Path(proc.args[0]).name} did not stop within {timeout} s of SIGINT:\n{tail}{native}'


def list_parameters(node, target, timeout=10.0):
    """Return the names of every parameter of ``target``."""
    from rcl_interfaces.srv import ListParameters

    cli = node.create_client(ListParameters, f'{target}/list_parameters')
    res = call(node, cli, ListParameters.Request(), timeout, resend=True)
    return sorted(res.result.names)


def dump_parameters(node, target, path, short_floats=False):
    """Write ``target``'s parameters as ``ros2 param dump`` does (nested YAML, PyYAML).

    With ``short_floats`` a float is written in Python's shortest form (``1e-06``, as
    some dumps write it), which PyYAML reads back as a string.
    """
    import yaml

    names = list_parameters(node, target)
    values = get_parameters(node, target, names)
    tree: dict = {}
    for name, value in zip(names, values, strict=True):
        *head, last = name.split('.')
        d = tree
        for h in head:
            d = d.setdefault(h, {})
        d[last] = value
    text = yaml.dump({target: {'ros__parameters': tree}}, default_flow_style=False)
    if short_floats:
        import re

        text = re.sub(r'(?<=: )(\d+)\.0e', r'\1e', text)
    Path(path).write_text(text)
    return dict(zip(names, values, strict=True))


def load_parameters(node, target, path):
    """Set ``target``'s parameters from a file one by one, as ``ros2 param load`` does.

    The file is read with PyYAML (``1e-06`` is then a string); every parameter goes in
    its own set. Returns the results, name -> (successful, reason).
    """
    import yaml

    doc = yaml.safe_load(Path(path).read_text())
    (section,) = doc.values()
    flat: dict = {}

    def walk(prefix, tree):
        for k, v in tree.items():
            name = f'{prefix}.{k}' if prefix else k
            if isinstance(v, dict):
                walk(name, v)
            else:
                flat[name] = v

    walk('', section['ros__parameters'])
    out = {}
    for name, value in flat.items():
        (r,) = set_parameters(node, target, {name: value})
        out[name] = (r.successful, r.reason)
    return out


def wait_for_text(path: Path, text: str, timeout=60.0, proc=None) -> bool:
    """Wait until the log file ``path`` holds ``text`` (or ``proc`` has exited)."""
    return wait_until(lambda: (path.exists() and text in path.read_text(errors='replace'))
                      or (proc is not None and proc.poll() is not None), timeout) and \
        text in path.read_text(errors='replace')


@contextmanager
def process_group(*cmd, log: Path, env=None):
    """Run a command in a process group of its own, as a terminal runs a foreground job.

    ``os.killpg(proc.pid, signal.SIGINT)`` is then a Ctrl-C: every process of the
    group gets it, the node's workers included. Whatever is left at the end is killed.
    """
    env = {**os.environ, 'RCUTILS_LOGGING_BUFFERED_STREAM': '0', 'PYTHONUNBUFFERED': '1',
           **(env or {})}
    out = open(log, 'w')  # noqa: SIM115 - closed below
    proc = subprocess.Popen([str(c) for c in cmd], stdout=out, stderr=subprocess.STDOUT,
                            env=env, start_new_session=True)
    try:
        yield proc
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
        out.close()
