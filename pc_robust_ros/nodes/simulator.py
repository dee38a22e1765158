"""The simulator node: sample plants of the uncertain model under each gain, logged to MCAP.

Interface
---------
- parameters: the ``model.*`` keys (the same model section as the synthesis
  nodes) and :data:`pc_robust_ros.params.SIM_SETTINGS`;
- subscribes to every topic of ``gain_topics`` (latched), and to the ``report``
  topic beside each; every new gain starts a run for that design;
- publishes, per run: ``~/states`` (S x n, dims ``samples``/``states``, one message
  per step), ``~/inputs`` (S x m), ``~/mean_square`` (sample mean of |x|^2),
  ``~/run_info`` (latched JSON), ``~/samples`` (latched, the Δ draws, S x d) and
  ``~/initial_state`` (latched, S x n);
- logs each run to ``<log_dir>/<stamp>_<design>/`` (MCAP + rosbag2 metadata.yaml):
  every published topic, the gain and the report received, and metadata records
  with the model, the versions and the seed.

Every gain is simulated on the *same* Δ draws and initial states (common random
numbers), drawn once from ``seed``, so designs are compared on equal terms.

Each gain runs as the controller it is. A discrete-time design (its report's
``sample_time`` T > 0) runs as a sampled controller with zero-order hold at T,
whatever ``controller_sample_time`` says (a differing one is warned about); a
continuous design acts continuously, or, when ``controller_sample_time`` > 0, is
sampled at that period (which shows what slow sampling does to a continuous gain).
``dt`` must divide the sample time: a parameter set that breaks this is refused, and
a design whose period it does not divide is an error that skips its run. A
discrete-time model (``model.sample_time``) is stepped at its own period, which ``dt``
must then equal. The run's ``run_info`` records the sample time used
(``controller_sample_time``, 0: continuous).
"""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray, String

from pc_robust_ros import __version__
from pc_robust_ros.core.draws import draw_deltas, draw_initial_states
from pc_robust_ros.core.errors import PcRobustError, ResultError
from pc_robust_ros.core.sampling import check_sampling
from pc_robust_ros.core.simulate import BatchSimulator
from pc_robust_ros.params import SIM_SETTINGS, ConfigError, check_sim_settings
from pc_robust_ros.runs import RunLogError
from pc_robust_ros.runs.errors import MessageError
from pc_robust_ros.runs.report import SynthesisReport
from pc_robust_ros.runs.schema import INPUT_LABELS, SAMPLE_LABELS, STATE_LABELS
from pc_robust_ros.runs.simulation import (
    SimulationLog,
    controller_label,
    design_label,
    report_topic,
)

from .messages import (
    LATCHED,
    matrix_to_msg,
    msg_to_matrix,
    subscribe_latched_and_volatile,
)
from .parameters import NodeParameters, run_node

__all__ = ['SimulatorNode', 'main']

# Settings a running node can take only at the next start: they fix the shared draws.
_FIXED = {'samples', 'seed', 'x0', 'x0_mode', 'x0_cov', 'gain_topics'}
#: States and inputs: reliable with a bounded queue (high rate, large messages).
STATES_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@dataclass
class _Run:
    topic: str
    K: np.ndarray
    gain_msg: Float64MultiArray
    received_ns: int


class SimulatorNode(Node):
    """Simulates sample plants under the gains it receives (default name ``f16_sim``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('f16_sim', **kwargs)
        self._params = NodeParameters(
            self, SIM_SETTINGS, fixed=_FIXED, model_fixed=True,
            fixed_reason='fixes the shared plant draws; set it in the parameter file and '
                         'restart the node',
            # A period dt does not divide is refused when it is set, and stops the node at
            # start-up, before anything runs.
            rules=check_sim_settings)
        start = self._params.snapshot()
        self._model = start.model
        self._gain_topics = self._resolve(start.settings['gain_topics'])
        self._deltas, self._x0 = self._draw(start.settings)

        self._lock = threading.Lock()
        self._reports: dict[str, tuple[int, str]] = {}
        self._last_gain: dict[str, np.ndarray] = {}
        self._queue: queue.Queue[_Run | None] = queue.Queue()
        self._stop = threading.Event()
        self._runs_done = 0
        self._current: dict[str, Any] | None = None
        self._last_run: dict[str, Any] | None = None
        self._log_error: str | None = None
        self._rejected: str | None = None
        #: Set once max_runs runs are done: run_node then stops the node, exit code 0.
        self.exit_event = threading.Event()

        self._states_pub = self.create_publisher(Float64MultiArray, '~/states', STATES_QOS)
        self._inputs_pub = self.create_publisher(Float64MultiArray, '~/inputs', STATES_QOS)
        self._ms_pub = self.create_publisher(Float64, '~/mean_square', STATES_QOS)
        self._info_pub = self.create_publisher(String, '~/run_info', LATCHED)
        self._samples_pub = self.create_publisher(Float64MultiArray, '~/samples', LATCHED)
        self._x0_pub = self.create_publisher(Float64MultiArray, '~/initial_state', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        group = MutuallyExclusiveCallbackGroup()
        for topic in self._gain_topics:
            # Gains from latched design nodes and from plain publishers (ros2 topic pub).
            subscribe_latched_and_volatile(
                self, Float64MultiArray, topic, lambda msg, t=topic: self._on_gain(t, msg),
                callback_group=group)
            subscribe_latched_and_volatile(
                self, String, report_topic(topic), lambda msg, t=topic: self._on_report(t, msg),
                callback_group=group)
        self.create_timer(1.0, self._publish_diagnostics,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self._worker = threading.Thread(target=self._work, name='f16_sim-runs', daemon=True)
        self._worker.start()
        settings = start.settings
        pace = (f'{settings["publish_rate"]:g} steps/s' if settings['publish_rate'] > 0 else
                f'real time x {settings["real_time_factor"]:g}'
                if settings['real_time_factor'] > 0 else 'as fast as possible')
        sampled = (f', continuous gains sampled every {settings["controller_sample_time"]:g} s'
                   if settings['controller_sample_time'] > 0 else '')
        self.get_logger().info(
            f'ready: model {self._model.hash}, {settings["samples"]} plants '
            f'(seed {settings["seed"]}), dt {settings["dt"]:g} s{sampled}, {self.steps} steps '
            f'per run ({pace}); following ' + ', '.join(self._gain_topics))

    # -- parameters ------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Return the number of steps of a run, ``duration / dt``."""
        settings = self._params.snapshot().settings
        return max(1, int(round(settings['duration'] / settings['dt'])))

    def _sample_time(self, report: SynthesisReport | None, settings: dict[str, Any],
                     design: str) -> tuple[float, float]:
        """Return the controller sample time to run (0: continuous) and the design's own.

        Raises ArgumentError, naming both, when dt does not divide it, or MessageError
        when the report's ``sample_time`` is not a number of seconds.
        """
        design_T = 0.0
        value = None if report is None else report.result.sample_time
        if value is not None:
            if not math.isfinite(value) or value < 0:
                raise MessageError(f'the design report\'s sample_time must be a number of '
                                   f'seconds >= 0, got {value!r}')
            design_T = float(value)
        asked = float(settings['controller_sample_time'])
        used = design_T if design_T > 0 else asked
        if design_T > 0 and asked > 0 and not math.isclose(asked, design_T, rel_tol=1e-9):
            self.get_logger().warning(
                f'{design} is a discrete gain: it runs at its design sample time '
                f'{design_T:g} s, not at controller_sample_time {asked:g} s')
        # A discrete-time model is controlled at its own period whatever was asked.
        return check_sampling(self._model, settings['dt'], used)[0], design_T

    def _skip(self, design: str, topic: str, why: Exception | str) -> None:
        reason = f'run of {design} ({topic}) skipped: {why}'
        self.get_logger().error(reason)
        with self._lock:
            self._rejected = reason
        self._publish_diagnostics()

    def _resolve(self, topics: list[str]) -> list[str]:
        """Return the gain topics fully qualified, or raise ConfigError naming a bad entry."""
        out = []
        for i, topic in enumerate(topics):
            try:
                out.append(self.resolve_topic_name(topic))
            except Exception as exc:  # noqa: BLE001 - rclpy raises RCLError for a bad name
                why = str(exc).splitlines()[0].removeprefix('failed to resolve name: ')
                raise ConfigError(f'gain_topics[{i}] = {topic!r} is not a valid topic name: '
                                  f'{why}') from None
        return out

    def _draw(self, settings: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        n = self._model.n
        rng = np.random.default_rng(settings['seed'])
        deltas = draw_deltas(rng, self._model, settings['samples'])
        # Unset x0: all ones for a fixed start; a zero mean for random starts, so
        # that E[x0 x0^T] is the covariance (identity by default) and the mean cost
        # estimates E[tr P_Δ(K)] weighted by it.
        x0 = settings['x0'] if settings['x0'] is not None else (
            np.ones(n) if settings['x0_mode'] == 'fixed' else np.zeros(n))
        if len(x0) != n:
            raise ConfigError(f'x0 must have {n} entries (one per state), got {len(x0)}')
        cov = None
        if settings['x0_cov'] is not None:
            if len(settings['x0_cov']) != n * n:
                raise ConfigError(f'x0_cov must have {n}x{n} = {n * n} entries, got '
                                  f'{len(settings["x0_cov"])}')
            cov = np.reshape(settings['x0_cov'], (n, n))
        try:
            x0s = draw_initial_states(rng, settings['samples'], n, settings['x0_mode'], x0, cov)
        except PcRobustError as exc:
            raise ConfigError(str(exc)) from None
        return deltas, x0s

    # -- gains -------------------------------------------------------------------
    def _on_report(self, topic: str, msg: String) -> None:
        with self._lock:
            self._reports[topic] = (self.get_clock().now().nanoseconds, msg.data)

    def _on_gain(self, topic: str, msg: Float64MultiArray) -> None:
        try:
            K = msg_to_matrix(msg, shape=(self._model.m, self._model.n))
        except PcRobustError as exc:
            reason = f'gain on {topic} rejected, no run started: {exc}'
            self.get_logger().error(reason)
            with self._lock:
                self._rejected = reason
            self._publish_diagnostics()
            return
        with self._lock:
            # A publisher that repeats its gain (ros2 topic pub does, every second)
            # starts one run, not one a second.
            same = topic in self._last_gain and np.array_equal(self._last_gain[topic], K)
            self._last_gain[topic] = K
        if same:
            self.get_logger().debug(f'the same gain again on {topic}: no new run')
            return
        self._queue.put(_Run(topic, K, msg, self.get_clock().now().nanoseconds))

    def _report_for(self, run: _Run, wait_s: float = 1.0
                    ) -> tuple[SynthesisReport | None, str]:
        """Return the synthesis report latched beside the gain, when it matches the gain.

        Raises ResultError when the report of the gain does not read as a report.
        """
        end = time.monotonic() + wait_s
        while True:
            with self._lock:
                entry = self._reports.get(run.topic)
            if entry is not None:
                try:
                    rep = json.loads(entry[1])
                    same = rep.get('K') is not None and np.allclose(rep['K'], run.K,
                                                                     rtol=1e-12, atol=0.0)
                except (ValueError, TypeError, AttributeError):
                    same = False
                if same:
                    return SynthesisReport.from_dict(rep), entry[1]
            if time.monotonic() >= end or self._stop.is_set():
                return None, ''
            time.sleep(0.02)

    # -- runs --------------------------------------------------------------------
    def _work(self) -> None:
        while not self._stop.is_set():
            try:
                run = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            if run is None:
                break
            try:
                self._simulate(run)
            except Exception as exc:  # noqa: BLE001 - one bad run must not end the node
                if self._stop.is_set():
                    break
                self.get_logger().error(f'run for {run.topic} failed: {type(exc).__name__}: '
                                        f'{exc}')

    def _open_log(self, design: str, info: dict[str, Any], log_dir: str
                  ) -> SimulationLog | None:
        if not log_dir:
            return None
        try:
            return SimulationLog(log_dir, design, node=self.get_fully_qualified_name(),
                                 model=self._model, info=info, version=__version__)
        except RunLogError as exc:
            self._logging_failed(exc)
            return None

    def _logging_failed(self, exc: RunLogError) -> None:
        msg = f'run logging failed, simulation goes on unlogged: {exc}'
        self.get_logger().error(msg)
        with self._lock:
            self._log_error = msg
        self._publish_diagnostics()

    def _simulate(self, run: _Run) -> None:
        try:
            report, report_text = self._report_for(run)
        except ResultError as exc:
            self._skip(design_label(run.topic, None), run.topic,
                       f'its report does not read as a synthesis report: {exc}')
            return
        settings = self._params.snapshot().settings
        design = design_label(run.topic, None if report is None else report.result)
        try:
            sample_time, design_sample_time = self._sample_time(report, settings, design)
        except PcRobustError as exc:
            self._skip(design, run.topic, exc)
            return
        if sample_time and not design_sample_time:
            # A continuous design run as a sampled controller: its own run name.
            design = f'{design}_sampled_T{sample_time:g}'
        steps = max(1, int(round(settings['duration'] / settings['dt'])))
        sim = BatchSimulator(self._model, run.K, self._deltas, self._x0, settings['dt'],
                             settings['divergence'], sample_time=sample_time)
        start = self.get_clock().now()
        run_id = f'{start.nanoseconds // 1_000_000}_{design}'
        info = {'run_id': run_id, 'design': design, 'gain_topic': run.topic,
                'gain': run.K.tolist(), 'seed': settings['seed'], 'samples': settings['samples'],
                'dt': settings['dt'], 'steps': steps, 'duration': steps * settings['dt'],
                'model_hash': self._model.hash, 'start_stamp_ns': start.nanoseconds,
                'x0_mode': settings['x0_mode'], 'divergence': settings['divergence'],
                'controller_sample_time': sim.sample_time,
                'design_sample_time': design_sample_time, 'hold_steps': sim.hold,
                'report_topic': report_topic(run.topic),
                'has_report': report is not None}
        log = self._open_log(design, info, settings['log_dir'])
        if log is not None:
            info['log_path'] = str(log.path)
        with self._lock:
            self._current = {'design': design, 'run_id': run_id, 'step': 0, 'steps': steps}

        def write(fn: str, *args: Any) -> None:
            # A logging failure is reported once; the simulation goes on unlogged.
            nonlocal log
            if log is None:
                return
            try:
                getattr(log, fn)(*args)
            except RunLogError as exc:
                self._logging_failed(exc)
                log.close()
                log = None

        path = None
        try:
            self._run_steps(run, report_text if report is not None else None, sim, settings, info,
                            steps, write, start)
        finally:
            # Whatever happened (a stop, a failed publish), finish the file properly.
            if log is not None:
                try:
                    log.close()
                    path = str(log.path)
                except RunLogError as exc:
                    self._logging_failed(exc)
        summary = {'design': design, 'run_id': run_id, 'steps': sim.k, 'log': path,
                   'controller': controller_label(sim.sample_time),
                   'stable_fraction': float(np.mean(sim.max_real_eig < 0)),
                   'diverged': int(sim.diverged.sum()),
                   'final_mean_square': float(np.mean(np.sum(sim.x ** 2, axis=1)))}
        with self._lock:
            self._current = None
            self._last_run = summary
            self._runs_done += 1
        self.get_logger().info(
            f'run {run_id} ({summary["controller"]}): {sim.k} steps, '
            f'{100 * summary["stable_fraction"]:.1f}% of plants '
            f'stable, {summary["diverged"]} diverged' + (f', logged to {path}' if path else ''))
        self._publish_diagnostics()
        limit = settings['max_runs']
        if limit and self._runs_done >= limit:
            self.get_logger().info(f'max_runs: {self._runs_done} runs done, exiting')
            self.exit_event.set()

    def _run_steps(self, run: _Run, report_text: str | None, sim: BatchSimulator,
                   settings: dict[str, Any], info: dict[str, Any], steps: int, write: Any,
                   start: Any) -> None:
        now = start.nanoseconds
        info_text = json.dumps(info)
        self._info_pub.publish(String(data=info_text))
        self._samples_pub.publish(matrix_to_msg(self._deltas, SAMPLE_LABELS))
        self._x0_pub.publish(matrix_to_msg(self._x0, STATE_LABELS))
        write('write_design', run.K, report_text, run.received_ns)
        write('write_start', info_text, self._deltas, self._x0, now)
        period = 0.0
        if settings['publish_rate'] > 0:
            period = 1.0 / settings['publish_rate']
        elif settings['real_time_factor'] > 0:
            period = settings['dt'] / settings['real_time_factor']
        t_wall = time.monotonic()
        for k in range(1, steps + 1):
            if self._stop.is_set():
                break
            x, u = sim.step()
            ms = float(np.mean(np.sum(x * x, axis=1)))
            now = self.get_clock().now().nanoseconds
            self._states_pub.publish(matrix_to_msg(x, STATE_LABELS))
            self._inputs_pub.publish(matrix_to_msg(u, INPUT_LABELS))
            self._ms_pub.publish(Float64(data=ms))
            write('write_step', x, u, ms, now)
            if k % 100 == 0:
                with self._lock:
                    if self._current is not None:
                        self._current['step'] = k
            if period > 0:
                t_wall += period
                delay = t_wall - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)

    # -- diagnostics ----------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            cur, last = self._current, self._last_run
            log_error, rejected, done = self._log_error, self._rejected, self._runs_done
        status = DiagnosticStatus(name=f'{self.get_name()}: simulation',
                                  hardware_id=self._model.hash)
        if log_error:
            status.level, status.message = DiagnosticStatus.ERROR, log_error
        elif rejected:
            status.level, status.message = DiagnosticStatus.WARN, rejected
        else:
            status.level = DiagnosticStatus.OK
            status.message = (f'running {cur["design"]}' if cur else f'{done} runs done')
        values: dict[str, Any] = {'runs_done': done, 'queued': self._queue.qsize(),
                                  'log_dir': self._params.snapshot().settings['log_dir']}
        if cur:
            values.update({'current_design': cur['design'], 'current_step': cur['step'],
                           'steps': cur['steps']})
        if last:
            values.update({f'last_{k}': v for k, v in last.items()})
        status.values = [KeyValue(key=k, value='' if v is None else str(v))
                         for k, v in values.items()]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        try:
            self._diag_pub.publish(arr)
        except Exception:  # noqa: BLE001, S110 - the context is shutting down
            pass

    def close(self) -> None:
        """Stop the current run and finish its log file."""
        self._stop.set()
        self._queue.put(None)
        self._worker.join(timeout=30)


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; exit 0 on a clean stop, 2 on bad parameters."""
    return run_node(SimulatorNode, 'f16_sim_node', num_threads=3, args=args)


if __name__ == '__main__':
    sys.exit(main())

