"""The synthesis report: a result as a synthesis node latches it on ``~/report``.

The report is one JSON object: the keys of the result
(:data:`~pc_robust_ros.core.result.RESULT_KEYS`), then what the node adds:
``parameters`` (the settings and model parameters solved with), ``model_hash``,
``node`` (its fully qualified name), ``wall_time_s``, ``gain_published``,
``gain_unchanged`` (only when no gain was published: whether an earlier one stays
latched) and ``gain_model`` (the ``model_hash`` and ``description`` of the model the
latched gain was designed for, or null). The simulator logs it beside the gain, and
``pc-robust compare`` reads it back from the run log: each reads it once, with
:meth:`SynthesisReport.from_dict`, and then uses its attributes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pc_robust_ros.core.record import (
    Record,
    boolean,
    json_value,
    key,
    number,
    record_of,
    text,
    to_jsonable,
)
from pc_robust_ros.core.result import RESULT_KEYS, SynthesisResult

__all__ = ['SynthesisReport', 'GainModel', 'REPORT_KEYS']

#: What the node adds to the result, in order.
REPORT_KEYS = ('parameters', 'model_hash', 'node', 'wall_time_s', 'gain_published',
               'gain_unchanged', 'gain_model')


@dataclass(frozen=True, kw_only=True)
class GainModel(Record):
    """The model the latched gain was designed for.

    Attributes
    ----------
    model_hash
        Its hash.
    description
        Its ``model.description``.
    """

    model_hash: str | None = key(text)
    description: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class SynthesisReport(Record):
    """A synthesis result with what the node that published it adds (module docstring).

    Attributes
    ----------
    result
        The result (its keys are the report's first keys).
    parameters
        The settings and model parameters the node solved with (ROS parameter values).
    model_hash, node
        The model's hash, and the node's fully qualified name.
    wall_time_s
        The node's time from the request to the answer, in seconds.
    gain_published, gain_unchanged
        Whether this result's gain was published; when not, whether an earlier gain
        stays latched.
    gain_model
        The model the latched gain was designed for (None: no gain latched yet).
    """

    result: SynthesisResult = field(default_factory=lambda: SynthesisResult.from_dict({}))
    parameters: Mapping[str, Any] | None = key(json_value)
    model_hash: str | None = key(text)
    node: str | None = key(text)
    wall_time_s: float | None = key(number)
    gain_published: bool | None = key(boolean)
    gain_unchanged: bool | None = key(boolean)
    gain_model: GainModel | None = key(record_of(GainModel))

    @classmethod
    def of(cls, result: SynthesisResult, *, parameters: Mapping[str, Any], model_hash: str,
           node: str, wall_time_s: float, gain_published: bool, gain_unchanged: bool | None,
           gain_model: GainModel | None) -> SynthesisReport:
        """Return the report a node publishes (``gain_unchanged`` written when no gain was)."""
        own = tuple(k for k in REPORT_KEYS if k != 'gain_unchanged' or not gain_published)
        return cls(result=result, parameters=parameters, model_hash=model_hash, node=node,
                   wall_time_s=wall_time_s, gain_published=gain_published,
                   gain_unchanged=gain_unchanged, gain_model=gain_model,
                   json_keys=(*result.written_keys(), *own))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = '') -> SynthesisReport:
        """Return the report of a JSON object: the result's keys, the node's, and the rest.

        Raises
        ------
        ResultError
            If ``d`` is not an object, or a key has a value of the wrong type.
        """
        if not isinstance(d, Mapping):
            return super().from_dict(d, where)  # raises, naming what it got
        result = SynthesisResult.from_dict({k: v for k, v in d.items() if k in RESULT_KEYS},
                                           where)
        rest = super().from_dict({k: v for k, v in d.items() if k not in RESULT_KEYS}, where)
        own = {k: getattr(rest, k) for k in cls.readers()}
        return cls(result=result, **own, json_keys=tuple(d), extra=rest.extra)

    def written_keys(self) -> tuple[str, ...]:
        """Return the keys :meth:`to_dict` writes: the result's, then the node's."""
        if self.json_keys is not None:
            return self.json_keys
        return (*self.result.written_keys(), *self.layout(), *self.extra)

    def to_dict(self) -> dict[str, Any]:
        """Return the report as plain JSON values, as the node publishes it."""
        result = self.result.to_dict()
        return {k: result[k] if k in RESULT_KEYS else to_jsonable(self.value_of(k))
                for k in self.written_keys()}
