"""The synthesis node: the uncertain model in ROS parameters, a service in, a latched gain out.

Interface
---------
- parameters: the ``model.*`` keys of the model file and the synthesis settings
  (:data:`pc_robust_ros.params.SYNTHESIS_SETTINGS`);
- service ``~/synthesize`` (std_srvs/Trigger): solve with the current parameters,
  answer after the gain is published; a call during a solve is answered at once
  with ``busy: ...``;
- topic ``~/gain`` (std_msgs/Float64MultiArray, latched): K, dims ``rows``/``cols``;
- topic ``~/report`` (std_msgs/String, latched): the JSON result, the parameters
  used and the model hash;
- ``/diagnostics``: last status, solve time, verification margin, the coverage asked
  for, the certified mass and how it was obtained, the scenario bounds.

The solve runs in a separate worker process, so the executor keeps serving
parameters, topics and diagnostics during it, and a solver crash cannot take
the node down.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from concurrent.futures import CancelledError, Future
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.core.names import Status
from pc_robust_ros.core.result import SynthesisResult
from pc_robust_ros.params import SYNTHESIS_SETTINGS, check_synthesis_settings
from pc_robust_ros.runs.report import GainModel, SynthesisReport

from .messages import LATCHED, REQUESTS, matrix_to_msg
from .parameters import NodeParameters, run_node
from .solve_worker import SolvePool, fork_early, release_early, solve_pool

__all__ = ['SynthesisNode', 'SynthesisLifecycleNode', 'main', 'lifecycle_main']

class _Synthesis:
    """What both synthesis nodes do: the worker, the latched gain and report, the service.

    The plain node opens all of it at once; the managed node opens it in steps, as its
    lifecycle transitions ask (:class:`SynthesisLifecycleNode`).
    """

    _params: NodeParameters

    def _open(self: Any, create_publisher: Any) -> None:
        """Start the worker and create the publishers (configure)."""
        self._busy = threading.Lock()
        self._state_lock = threading.Lock()
        self._last: SynthesisReport | None = None
        self._last_gain: np.ndarray | None = None
        self._last_report: String | None = None
        self._gain_model: GainModel | None = None
        self._closing = False
        self._publishing = False
        self._pool = solve_pool()
        self._group = ReentrantCallbackGroup()
        self._diag_group = MutuallyExclusiveCallbackGroup()
        self._gain_pub = create_publisher(Float64MultiArray, '~/gain', LATCHED)
        self._report_pub = create_publisher(String, '~/report', LATCHED)
        self._diag_pub = create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._service = self._diag_timer = self._start_timer = None

    def _open_service(self: Any) -> None:
        """Open ``~/synthesize``, publish, start the diagnostics (activate)."""
        self._publishing = True
        self._service = self.create_service(Trigger, '~/synthesize', self._on_synthesize,
                                            qos_profile=REQUESTS, callback_group=self._group)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics,
                                             callback_group=self._diag_group)
        if self._params.snapshot().settings['synthesize_on_start']:
            self._start_timer = self.create_timer(0.0, self._synthesize_on_start,
                                                  callback_group=self._group)

    def _close_service(self: Any) -> None:
        """Close ``~/synthesize`` and stop publishing (deactivate)."""
        self._publishing = False
        for name, destroy in (('_service', self.destroy_service),
                              ('_diag_timer', self.destroy_timer),
                              ('_start_timer', self.destroy_timer)):
            entity = getattr(self, name)
            if entity is not None:
                destroy(entity)
                setattr(self, name, None)

    def _ready(self: Any, what: str) -> None:
        now = self._params.snapshot()
        m = now.model
        self.get_logger().info(
            f'{what}: model {m.hash} ({m.n} states, {m.m} inputs, {m.d} random parameters), '
            f'method {now.settings["method"]}')

    # -- synthesis ---------------------------------------------------------------
    def _synthesize_on_start(self) -> None:
        if self._start_timer is not None:
            self._start_timer.cancel()
            self.destroy_timer(self._start_timer)
            self._start_timer = None
        ok, message = self.synthesize()
        self.get_logger().info(f'synthesis on start: {message}')

    def _on_synthesize(self, request: Trigger.Request, response: Trigger.Response
                       ) -> Trigger.Response:
        try:
            response.success, response.message = self.synthesize()
        except Exception as exc:  # noqa: BLE001 - a bug must not take the node down
            self.get_logger().error(f'synthesis failed: {type(exc).__name__}: {exc}')
            response.success, response.message = False, f'error: {type(exc).__name__}: {exc}'
        return response

    def synthesize(self) -> tuple[bool, str]:
        """Solve with the current parameters and publish; return (success, one-line message)."""
        if not self._busy.acquire(blocking=False):
            return False, ('busy: a synthesis is running; call again when it has answered '
                           '(nothing was queued)')
        try:
            now = self._params.snapshot()
            model_params, settings, model = now.model_parameters, now.settings, now.model
            t0 = time.perf_counter()
            try:
                fut: Future = self._pool.submit(model, settings)
                result = SynthesisResult.from_dict(fut.result())
            except (BrokenProcessPool, CancelledError, RuntimeError) as exc:
                if self._closing:
                    return False, 'shutting down: the synthesis was stopped, nothing published'
                self._pool = SolvePool()
                result = SynthesisResult.error(f'the solver process died ({exc})')
            wall = time.perf_counter() - t0
            if self._closing:
                return False, 'shutting down: the result was not published'
            if not self._publishing:
                return False, 'inactive: the node was deactivated during the solve; nothing ' \
                              'published'
            ok = result.ok
            if ok:
                self._gain_pub.publish(matrix_to_msg(result.K))
                self._last_gain = result.K
                self._gain_model = GainModel(model_hash=model.hash, description=model_params.get(
                    'model.description', ''))
            # The model the latched gain was designed for: this one, or (after a refused
            # solve) an earlier one, never a half-applied change.
            report = SynthesisReport.of(
                result, parameters={**settings, **model_params}, model_hash=model.hash,
                node=self.get_fully_qualified_name(), wall_time_s=wall, gain_published=ok,
                gain_unchanged=None if ok else self._last_gain is not None,
                gain_model=self._gain_model)
            self._last_report = String(data=json.dumps(report.to_dict(), allow_nan=False))
            self._report_pub.publish(self._last_report)
            with self._state_lock:
                self._last = report
            self._publish_diagnostics()
            message = _one_line(result)
            if ok:
                self.get_logger().info(f'synthesis: {message}')
            else:
                self.get_logger().warning(f'synthesis refused, gain unchanged: {message}')
            return ok, message
        finally:
            self._busy.release()

    # -- diagnostics ------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._state_lock:
            last = self._last
        status = DiagnosticStatus(name=f'{self.get_name()}: synthesis',
                                  hardware_id=self._params.snapshot().model.hash)
        busy = self._busy.locked()
        if last is None:
            status.level, status.message = DiagnosticStatus.OK, 'no synthesis yet'
        elif last.result.status == Status.OPTIMAL:
            stable = last.result.verification.robustly_stable
            status.level = DiagnosticStatus.OK if stable else DiagnosticStatus.WARN
            status.message = (f'{Status.OPTIMAL}' if stable else
                              f'{Status.OPTIMAL}, but the gain is not stable over the whole '
                              'support')
        else:
            status.level = DiagnosticStatus.ERROR
            status.message = f'{last.result.status}: gain not updated'
        values: dict[str, Any] = {'busy': busy}
        if last is not None:
            values.update(_diagnostic_values(last))
        status.values = [KeyValue(key=k, value='' if v is None else str(v))
                         for k, v in values.items()]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    def close(self) -> None:
        """Stop taking work and end the worker process (a solve in progress is dropped)."""
        self._closing = True
        self._pool.close()


class SynthesisNode(_Synthesis, Node):
    """PC/MC/worst-case EMS synthesis as a ROS 2 node (default name ``pc_synthesis``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pc_synthesis', **kwargs)
        self._params = NodeParameters(self, SYNTHESIS_SETTINGS, rules=check_synthesis_settings)
        self._open(self.create_publisher)
        self._open_service()
        self._ready('ready')


class SynthesisLifecycleNode(_Synthesis, LifecycleNode):
    """The synthesis node as a managed (lifecycle) node, for launch systems and managers.

    - unconfigured: the parameters are declared (``ros2 param set`` works), nothing else;
    - configure: validate the parameters and build the model (a bad one fails the
      transition, with the reason logged), start the solve worker;
    - activate: open ``~/synthesize``, publish the latched gain (and
      ``synthesize_on_start``); deactivate: close it and stop publishing;
    - cleanup and shutdown: end the worker and release the publishers.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pc_synthesis', **kwargs)
        self._params = NodeParameters(self, SYNTHESIS_SETTINGS, rules=check_synthesis_settings,
                                      load=False)
        self._configured = False
        self.get_logger().info('ready: unconfigured (configure, then activate)')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, build the model, start the worker."""
        try:
            self._params.load()
        except PcRobustError as exc:
            self.get_logger().error(f'configure failed: {str(exc).splitlines()[0]}')
            return TransitionCallbackReturn.FAILURE
        self._open(self.create_lifecycle_publisher)
        self._configured = True
        self._ready('configured')
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish the latched gain again and open ``~/synthesize``."""
        ret = super().on_activate(state)  # the lifecycle publishers
        if self._last_gain is not None and self._last_report is not None:
            self._gain_pub.publish(matrix_to_msg(self._last_gain))
            self._report_pub.publish(self._last_report)
        self._open_service()
        self.get_logger().info('active: ~/synthesize is open')
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close ``~/synthesize``; publish nothing more."""
        self._close_service()
        self.get_logger().info('inactive: ~/synthesize is closed, nothing is published')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End the worker and release the publishers."""
        self._release()
        self.get_logger().info('unconfigured: worker ended, publishers released')
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything, from any state."""
        self._release()
        return super().on_shutdown(state)

    def _release(self) -> None:
        self._close_service()
        if self._configured:
            self._configured = False
            self._closing = True
            self._pool.close()
            for pub in (self._gain_pub, self._report_pub, self._diag_pub):
                self.destroy_lifecycle_publisher(pub)
        self._params.unload()

    def close(self) -> None:
        """End the worker (a stop of the process, in whatever state)."""
        if self._configured:
            super().close()


def _diagnostic_values(report: SynthesisReport) -> dict[str, Any]:
    """Return the diagnostics of the last synthesis (key -> value; None is shown as '')."""
    r = report.result
    v, cov, sc = r.verification, r.coverage, r.scenario
    mre, rad = v.max_real_eig, v.max_spectral_radius
    # A stability margin either way: -max Re λ, or 1 - max |λ| in discrete time.
    margin = (None if mre is None else -mre) if rad is None else 1.0 - rad
    return {
        'status': r.status, 'solve_time_s': r.solve_time_s, 'sample_time': r.sample_time,
        'verification_margin': margin, 'max_real_eig': mre, 'max_spectral_radius': rad,
        'trace_y': r.trace_y, 'p_norm': r.p_norm, 'certified_mass': r.certified_mass,
        'certified_mass_method': r.certified_region.mass_method,
        'coverage': 0.0 if cov is None else cov.requested,
        'coverage_met': None if cov is None else cov.met,
        'scenario_epsilon': r.scenario_epsilon,
        'scenario_epsilon_a_posteriori': None if sc is None else sc.a_posteriori_epsilon,
        'method': r.method, 'model_hash': report.model_hash, 'reason': r.reason or '',
    }


def _one_line(r: SynthesisResult) -> str:
    if r.status == Status.OPTIMAL and r.trace_y is not None:
        T = r.sample_time or 0
        cov, mass = r.coverage, r.certified_mass
        return (f'{r.status}: tr Y = {r.trace_y:.6f}, ||P|| = {r.p_norm:.2f}, '
                + (f'sample time {T:g} s, ' if T else '')
                + (f'coverage {cov.requested:g}: certified mass {mass:.6g} '
                   f'({cov.certificate}), ' if cov and mass is not None else '')
                + f'solve {1e3 * r.solve_time_s:.1f} ms ({r.solver})')
    reason = r.reason.splitlines()[0] if r.reason else ''
    return f'{r.status}: {reason}'[:500]


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; exit 0 on a clean stop, 2 on bad parameters."""
    try:
        if not rclpy.ok():  # no context yet, so no DDS thread: fork the worker now
            fork_early()
        return run_node(SynthesisNode, 'synthesis_node', num_threads=4, args=args)
    finally:
        release_early()


def lifecycle_main(args: list[str] | None = None) -> int:
    """Run the managed node until SIGINT or SIGTERM (exit 0; 2 on unknown parameters)."""
    return run_node(SynthesisLifecycleNode, 'synthesis_lifecycle_node', num_threads=4,
                    args=args)


if __name__ == '__main__':
    sys.exit(main())
