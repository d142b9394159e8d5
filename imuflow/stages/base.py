"""What every stage shares: typed params from its service's manifest, and a report.

A *stage* is a plain object (no Zenoh, no Rerun) that a service process, a CLI verb, the
experiment and a unit test all run the same way::

    lpf = Prefilter.from_params({"passband_hz": 8.0})
    out = lpf.process(samples)          # an ImuSamples in, an ImuSamples (maybe empty) out
    tail = lpf.finish()

- ``from_params(params, report=None)`` builds the stage from a params dict: the service
  manifest's defaults (``services/<name>/service.yaml``, the one place where a param's type,
  default, unit and help are written) under the given values, checked against the manifest
  and turned into the stage's ``Params`` dataclass. A value the stage cannot use raises
  :class:`ParamError`, which names the param.
- ``process(batch)`` (or ``process(batch, input)`` for a stage with several inputs) returns
  the stage's output for that batch (None when it has none yet), ``finish()`` what remains at
  the end of the stream.
- Counters, facts, warnings and notes go to ``report``: a :class:`Report` by default; the
  runtime's node offers the same four (``count``, ``info``, ``warn``, ``note``), so a service
  passes its node and the stage's warnings reach the status, the log and Rerun.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from imuflow.errors import UserInputError

__all__ = ["Checked", "ManifestParamError", "ParamError", "Report", "StageWarning", "stage_params"]


class ParamError(UserInputError):
    """A param value a stage cannot use; ``field`` names the param, ``message`` says why and
    what is accepted."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"params.{field}: {message}")


class ManifestParamError(ParamError):
    """A value its service manifest does not accept (unknown name, type, range, choices)."""


@dataclasses.dataclass(frozen=True)
class StageWarning:
    """A warning a user should see; ``t_ns`` is the sensor time it refers to (or None)."""

    message: str
    t_ns: int | None = None


class Report:
    """Counters, facts and warnings of a stage run outside a pipeline (see module docstring).

    Attributes
    ----------
    counters : dict[str, int]
    info : dict[str, str]
        Facts for the status and the end-of-run summary (``summary``, ``design``, ...).
    warnings : list[StageWarning]
    notes : list[StageWarning]
        Events worth a line in the status log that are not warnings (a noise model taken).
    """

    def __init__(self):
        self.counters: dict[str, int] = {}
        self.info: dict[str, str] = {}
        self.warnings: list[StageWarning] = []
        self.notes: list[StageWarning] = []

    def count(self, name: str, k: int = 1) -> None:
        """Add ``k`` to counter ``name`` (created at 0)."""
        self.counters[name] = self.counters.get(name, 0) + int(k)

    def warn(self, message: str, t_ns: int | None = None) -> None:
        """A warning a user should see, at sensor time ``t_ns`` when it refers to one."""
        self.warnings.append(StageWarning(message, None if t_ns is None else int(t_ns)))

    def note(self, message: str, t_ns: int | None = None) -> None:
        """An event for the status log that is not a warning."""
        self.notes.append(StageWarning(message, None if t_ns is None else int(t_ns)))


def stage_params(params_cls, service: str, given: Mapping | None = None):
    """The typed params of a stage: ``service``'s manifest defaults under ``given``.

    Every given value is checked against the manifest (unknown name, type, range, choices:
    :class:`ParamError`); values of params the dataclass does not declare (Rerun pacing
    such as ``log_every``) are checked but not passed on.

    Parameters
    ----------
    params_cls : a dataclass whose fields are a subset of the manifest's params
    service : built-in service name (``"prefilter"``)
    given : param values (a pipeline node's ``params``, or a test's few)
    """
    from imuflow.manifest import builtin_manifest

    m = builtin_manifest(service)
    values = m.defaults()
    for name, value in (given or {}).items():
        spec = m.params.get(name)
        if spec is None:
            raise ManifestParamError(name, f"unknown param of {service}; accepted: "
                                           f"{', '.join(m.params)}")
        problem = spec.check(value)
        if problem:
            raise ManifestParamError(name, problem)
        values[name] = float(value) if spec.type == "float" and isinstance(value, int) else value
    fields = {f.name for f in dataclasses.fields(params_cls)}
    missing = fields - set(m.params)
    if missing:
        raise TypeError(f"{params_cls.__name__} declares {sorted(missing)}, not params of {service}")
    return params_cls(**{k: v for k, v in values.items() if k in fields})


class Checked:
    """Mixin of a stage whose params ``imuflow check`` can verify before a run: by building
    the stage (:meth:`validate`; a stage may check more there) and reporting the
    :class:`ParamError`."""

    @classmethod
    def validate(cls, params=None) -> None:
        cls.from_params(params)

    @classmethod
    def check(cls, params=None):
        """``(param, problem)`` pairs: what the stage cannot use in ``params``, by param.

        Values the manifest itself rejects are not repeated here: whoever checks params
        against the manifest (``imuflow check``, the CLI's options) reports them.
        """
        try:
            cls.validate(params)
        except ManifestParamError:
            return
        except ParamError as e:
            yield e.field, e.message
