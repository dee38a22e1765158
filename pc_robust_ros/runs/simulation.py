"""The simulator's run layout: which topics a run holds, and the log that writes them.

A run of the simulator node ``<node>`` (e.g. ``/f16_sim``) for the gain on
``<gain_topic>`` holds

- ``<node>/states`` (S x n per step), ``<node>/inputs`` (S x m), ``<node>/mean_square``;
- latched: ``<node>/run_info`` (JSON), ``<node>/samples`` (the Δ draws, S x d),
  ``<node>/initial_state`` (S x n);
- the gain as received (latched, ``<gain_topic>``) and, when the design node latched
  one beside it, its synthesis report (:func:`report_topic`);
- MCAP metadata records: ``model`` (hash, sizes, flat parameters), ``versions``,
  ``seed`` and ``run`` (the run_info values, for a run whose topics are lost).

``run_info`` says how the gain acted: ``controller_sample_time`` (seconds; 0 for
``u = K x(t)``, ``T > 0`` for a sampled controller with zero-order hold at period T),
``design_sample_time`` (the ``sample_time`` of the design's report: > 0 for a
discrete-time design) and ``hold_steps`` (``T / dt``). Runs logged before these keys
existed are continuous.

The simulator node writes its runs through :class:`SimulationLog`, and so do the
tests of ``pc-robust compare``: one layout, one writer.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.core.result import SynthesisResult, design_name

from .metadata import model_metadata, versions_metadata
from .schema import (
    FLOAT64,
    FLOAT64_MULTIARRAY,
    GAIN_LABELS,
    INPUT_LABELS,
    SAMPLE_LABELS,
    STATE_LABELS,
    STRING,
)
from .writer import RunWriter

__all__ = ['SIM_TOPICS', 'SimulationLog', 'report_topic', 'design_label', 'controller_label']

#: The simulator's own topics, below its node name: (name, type, QoS preset, labels).
SIM_TOPICS = (
    ('states', FLOAT64_MULTIARRAY, 'reliable', STATE_LABELS),
    ('inputs', FLOAT64_MULTIARRAY, 'reliable', INPUT_LABELS),
    ('mean_square', FLOAT64, 'reliable', None),
    ('run_info', STRING, 'latched', None),
    ('samples', FLOAT64_MULTIARRAY, 'latched', SAMPLE_LABELS),
    ('initial_state', FLOAT64_MULTIARRAY, 'latched', STATE_LABELS),
)


def report_topic(gain_topic: str) -> str:
    """Return the topic of the synthesis report beside a gain (``.../gain`` -> ``.../report``)."""
    head, _, last = gain_topic.rpartition('/')
    return f'{head}/report' if last == 'gain' else f'{gain_topic}_report'


def design_label(gain_topic: str, result: SynthesisResult | None) -> str:
    """Return a run's design name: from the synthesis result, else the gain topic's node."""
    base = gain_topic.strip('/').split('/')[0] if gain_topic.strip('/') else 'design'
    return design_name(result, for_path=True) or base


def controller_label(sample_time: float | None) -> str:
    """Return how a gain acted: ``continuous``, or ``ZOH T=0.4 s`` for a sampled one."""
    return f'ZOH T={sample_time:g} s' if sample_time else 'continuous'


class SimulationLog:
    """The log of one simulator run (see the module docstring).

    Parameters
    ----------
    log_dir
        The directory that holds the runs.
    design
        The design's name, part of the run's directory name.
    node
        The simulator's fully qualified name, e.g. ``/f16_sim``.
    model
        The model simulated (its metadata record).
    info
        The run's ``run_info``: at least ``gain_topic``, ``seed`` and ``samples``.
    version
        The package version recorded with the library versions.
    **writer_options
        Passed to :class:`~pc_robust_ros.runs.writer.RunWriter` (``stamp``,
        ``chunk_size``, ``flush_period_s``, ...).

    Raises
    ------
    RunLogError
        If the run cannot be created.
    """

    def __init__(self, log_dir: str | Path, design: str, *, node: str, model: UncertainModel,
                 info: Mapping[str, Any], version: str, **writer_options: Any) -> None:
        self.node = node
        self.gain_topic = str(info['gain_topic'])
        self.report_topic = report_topic(self.gain_topic)
        self.writer = RunWriter(log_dir, design, metadata={
            'model': model_metadata(model),
            'versions': {**versions_metadata(), 'pc_robust_ros': version},
            'seed': {'seed': str(info['seed']), 'samples': str(info['samples'])},
            'run': {k: json.dumps(v) for k, v in info.items()}}, **writer_options)
        for name, kind, qos, labels in SIM_TOPICS:
            self.writer.add_topic(f'{node}/{name}', kind, qos=qos, labels=labels)
        self.writer.add_topic(self.gain_topic, FLOAT64_MULTIARRAY, qos='latched',
                              labels=GAIN_LABELS)
        self.writer.add_topic(self.report_topic, STRING, qos='latched')

    @property
    def path(self) -> Path:
        """Return the run directory."""
        return self.writer.path

    def _times(self, t_ns: int) -> dict[str, int]:
        return {'log_time_ns': t_ns, 'publish_time_ns': t_ns}

    def write_design(self, K: np.ndarray, report_text: str | None, t_ns: int) -> None:
        """Log the gain as received and the synthesis report beside it (if any)."""
        self.writer.write_matrix(self.gain_topic, K, **self._times(t_ns))
        if report_text is not None:
            self.writer.write_string(self.report_topic, report_text, **self._times(t_ns))

    def write_start(self, info_text: str, deltas: np.ndarray, x0: np.ndarray, t_ns: int
                    ) -> None:
        """Log the latched start of a run: its run_info, the Δ draws, the initial states."""
        self.writer.write_string(f'{self.node}/run_info', info_text, **self._times(t_ns))
        self.writer.write_matrix(f'{self.node}/samples', deltas, **self._times(t_ns))
        self.writer.write_matrix(f'{self.node}/initial_state', x0, **self._times(t_ns))

    def write_step(self, x: np.ndarray, u: np.ndarray, mean_square: float, t_ns: int) -> None:
        """Log one step: the states, the inputs and E|x|^2 over the plants."""
        self.writer.write_matrix(f'{self.node}/states', x, **self._times(t_ns))
        self.writer.write_matrix(f'{self.node}/inputs', u, **self._times(t_ns))
        self.writer.write_float64(f'{self.node}/mean_square', mean_square, **self._times(t_ns))

    def close(self) -> None:
        """Finish the run (idempotent)."""
        self.writer.close()
