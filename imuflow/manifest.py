"""Service manifests: what a service consumes, produces and accepts as parameters.

A service is a folder with ``service.yaml``::

    name: prefilter
    summary: Optimal FIR low-pass that removes short-term errors above the motion band.
    entry: node.py:Prefilter          # Python: file.py:Class or file.py:function
    # entry: {command: ["./mynode", "--fast"]}   # any language speaking Zenoh + the schemas
    stage: imuflow.stages.prefilter:Prefilter   # optional: the stage object the entry runs;
                                       # its check(params) and describe(params) serve
                                       # `imuflow check` (or ``check: file.py:function``)
    source: false                      # true: no inputs, starts last, sends end-of-stream
    inputs:
      imu: {schema: ImuBatch, required: true, help: "raw IMU"}
    outputs:
      imu: {schema: ImuBatch, help: "filtered IMU, timestamps compensated for the delay"}
    params:
      passband_hz: {type: float, default: 10.0, unit: Hz, min: 0, help: "motion band edge"}
      path: {type: str, default: "", file: in, help: "a file to read (relative to the pipeline file)"}
      method: {type: str, default: remez, choices: [remez, firls], help: "design method"}
    example: |
      - id: lpf
        service: prefilter
        inputs: {imu: sim/imu}

A param marked ``secret: true`` (a signing key, a password) is never shown: a node's params
query, the run folder's ``pipeline.json`` and the messages about a wrong value give
:data:`REDACTED` instead of its value (:func:`redact`).

Resolution of a pipeline's ``service:`` field (in this order): a path to a service folder
(``./my_services/foo``), a built-in folder under ``services/``, an installed plugin (entry
point group ``imuflow.services``), or ``package.module:Class`` whose class has a
``MANIFEST`` attribute (a dict in the form above, or a path to a ``service.yaml``).
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from imuflow.msg.codec import MESSAGE_TYPES

SERVICES_DIR = Path(__file__).resolve().parent / "services"
"""The built-in services folder: in a checkout a link to the top-level ``services/``, in an
installed wheel the copy pyproject.toml packs there."""

ENTRY_POINT_GROUP = "imuflow.services"

PARAM_TYPES = {"float": (float, int), "int": (int,), "str": (str,), "bool": (bool,),
               "list": (list,), "dict": (dict,), "any": (object,)}


REDACTED = "<redacted>"
"""What the value of a ``secret`` param is replaced with wherever it would be shown or stored."""


def redact(params: dict, secrets) -> dict:
    """A copy of ``params`` with the values of the params named in ``secrets`` that are set
    (not empty) replaced by :data:`REDACTED`."""
    return {k: REDACTED if k in secrets and v not in (None, "") else v for k, v in params.items()}


class ManifestError(ValueError):
    """A service manifest that is missing or malformed."""


@dataclass
class Port:
    name: str
    schema: str
    required: bool = True
    help: str = ""


@dataclass
class Param:
    name: str
    type: str
    default: object = None
    unit: str = ""
    help: str = ""
    choices: list | None = None
    min: float | None = None
    max: float | None = None
    required: bool = False
    file: str | None = None       # "in": names a file that must exist; "out": one written
    secret: bool = False          # a key or password: never shown, queried or written out

    def names_file(self, value) -> bool:
        """True if ``value`` of this param is a file path (not a link such as
        ``udpin:host:port``, not a device, not a built-in name without a suffix)."""
        if not self.file or not isinstance(value, str) or not value:
            return False
        if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", value) or value.startswith("/dev/"):
            return False
        return bool(Path(value).suffix) or "/" in value

    def accepted(self) -> str:
        """Human description of the accepted values."""
        s = self.type
        if self.choices:
            s += " one of " + ", ".join(map(repr, self.choices))
        if self.min is not None or self.max is not None:
            s += f" in [{self.min if self.min is not None else '-inf'}, " \
                 f"{self.max if self.max is not None else 'inf'}]"
        if self.unit:
            s += f" ({self.unit})"
        return s

    def check(self, value) -> str | None:
        """None if ``value`` is acceptable, else what is wrong (a secret's value not shown)."""
        types = PARAM_TYPES[self.type]
        if value is None and not self.required:
            return None
        shown = REDACTED if self.secret else repr(value)
        if isinstance(value, bool) and self.type in ("float", "int"):
            return f"got {shown}, expected {self.accepted()}"
        if not isinstance(value, types):
            return f"got {type(value).__name__} {shown}, expected {self.accepted()}"
        if self.choices and value not in self.choices:
            return f"got {shown}, expected {self.accepted()}"
        if isinstance(value, float) and not math.isfinite(value) and not _same_special(value, self.default):
            # NaN compares false with every bound and inf passes a lone minimum; a non-finite
            # value is accepted only where the manifest gives it a meaning (its default)
            return f"got {shown}, expected a finite {self.accepted()}"
        if self.min is not None and value < self.min:
            return f"got {shown}, below the minimum {self.min}"
        if self.max is not None and value > self.max:
            return f"got {shown}, above the maximum {self.max}"
        return None


def _same_special(value: float, default) -> bool:
    """True if ``value`` (NaN or an infinity) is what the param's ``default`` is too."""
    if not isinstance(default, float):
        return False
    return (math.isnan(value) and math.isnan(default)) or value == default


@dataclass
class Manifest:
    name: str
    summary: str
    entry: object                     # "file.py:Name", {"command": [...]}, or a Python object
    folder: Path | None
    source: bool = False
    inputs: dict[str, Port] = field(default_factory=dict)
    outputs: dict[str, Port] = field(default_factory=dict)
    params: dict[str, Param] = field(default_factory=dict)
    example: str = ""
    dynamic_inputs: bool = False      # accepts inputs under any name (e.g. the recorder)
    check: str | None = None          # "file.py:function": params -> [(param, problem)]
    stage: str | None = None          # "module:Class" of imuflow.stages the service runs
    rerun_views: list = field(default_factory=list)  # views for the default blueprint

    def defaults(self) -> dict:
        return {p.name: p.default for p in self.params.values()}

    @property
    def secrets(self) -> list[str]:
        """The names of the ``secret`` params (keys, passwords)."""
        return [p.name for p in self.params.values() if p.secret]

    @property
    def is_command(self) -> bool:
        return isinstance(self.entry, dict) and "command" in self.entry


def _ports(raw, where: str) -> dict[str, Port]:
    ports = {}
    for name, spec in (raw or {}).items():
        if isinstance(spec, str):
            spec = {"schema": spec}
        schema = spec.get("schema")
        if schema not in MESSAGE_TYPES:
            raise ManifestError(f"{where}: port {name!r} has schema {schema!r}; known schemas: "
                                f"{', '.join(sorted(MESSAGE_TYPES))}")
        ports[name] = Port(name, schema, bool(spec.get("required", True)), spec.get("help", ""))
    return ports


def parse_manifest(raw: dict, where: str, folder: Path | None = None, entry=None) -> Manifest:
    """Build a :class:`Manifest` from its YAML dict; ``where`` names it in errors."""
    if not isinstance(raw, dict):
        raise ManifestError(f"{where}: a manifest is a mapping")
    for key in ("name", "summary"):
        if key not in raw:
            raise ManifestError(f"{where}: missing {key!r}")
    params = {}
    for name, spec in (raw.get("params") or {}).items():
        spec = dict(spec)
        ptype = spec.pop("type", "any")
        if ptype not in PARAM_TYPES:
            raise ManifestError(f"{where}: param {name!r} type {ptype!r}; accepted {list(PARAM_TYPES)}")
        params[name] = Param(name, ptype, **spec)
    return Manifest(
        name=raw["name"], summary=raw["summary"], entry=entry if entry is not None else raw.get("entry"),
        folder=folder, source=bool(raw.get("source", False)),
        inputs=_ports(raw.get("inputs"), where), outputs=_ports(raw.get("outputs"), where),
        params=params, example=raw.get("example", ""),
        dynamic_inputs=bool(raw.get("dynamic_inputs", False)), check=raw.get("check"),
        stage=raw.get("stage"),
        rerun_views=list(raw.get("rerun_views") or []))


def load_folder(folder: Path) -> Manifest:
    path = folder / "service.yaml"
    if not path.is_file():
        raise ManifestError(f"{folder}: no service.yaml")
    with open(path) as f:
        raw = yaml.safe_load(f)
    return parse_manifest(raw, str(path), folder)


@functools.lru_cache(maxsize=None)
def builtin_manifest(name: str) -> Manifest:
    """The manifest of built-in service ``name`` (read once; stages take their defaults here)."""
    folder = SERVICES_DIR / name
    if not (folder / "service.yaml").is_file():
        raise ManifestError(f"no built-in service {name!r}; built-in: {', '.join(builtin_services())}")
    return load_folder(folder)


def builtin_services() -> list[str]:
    """Names of the built-in services (folders of ``services/`` with a manifest)."""
    if not SERVICES_DIR.is_dir():
        return []
    return sorted(p.name for p in SERVICES_DIR.iterdir() if (p / "service.yaml").is_file())


def resolve(service: str, base_dir: Path | None = None) -> Manifest:
    """Find the manifest of a pipeline's ``service:`` value (see the module docstring)."""
    if not isinstance(service, str) or not service:
        raise ManifestError("service must be a non-empty string")
    base_dir = base_dir or Path.cwd()
    if service.startswith((".", "/")) or os.sep in service and ":" not in service:
        folder = (base_dir / service).resolve()
        return load_folder(folder)
    if (SERVICES_DIR / service / "service.yaml").is_file():
        return builtin_manifest(service)
    eps = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    for ep in eps:
        if ep.name == service:
            return _from_object(ep.value, f"entry point {service!r}")
    if ":" in service:
        return _from_object(service, service)
    raise ManifestError(
        f"unknown service {service!r}; built-in: {', '.join(builtin_services())}; "
        f"plugins: {', '.join(ep.name for ep in eps) or 'none installed'}; "
        "or give a folder path (./x) or module:Class")


def _from_object(target: str, where: str) -> Manifest:
    module_name, _, attr = target.partition(":")
    try:
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as e:
        raise ManifestError(f"{where}: cannot import {target!r}: {e}") from None
    raw = getattr(obj, "MANIFEST", None)
    if raw is None:
        raise ManifestError(f"{where}: {target} has no MANIFEST attribute")
    if isinstance(raw, (str, Path)):
        with open(raw) as f:
            raw = yaml.safe_load(f)
    return parse_manifest(raw, where, None, entry=target)


def is_plugin_folder(manifest: Manifest) -> bool:
    """True for a service folder outside the built-in ``services/``: its code (``node.py``,
    ``check:``, a ``stage:`` it names) is anyone's, imported only to run it."""
    return manifest.folder is not None and \
        Path(manifest.folder).resolve().parent != SERVICES_DIR.resolve()


def service_package(manifest: Manifest) -> str:
    """Import name of a service folder as a package (``imuflow_service_<name>``), so that its
    ``node.py`` can import its other modules relatively (``from .views import ...``)."""
    import sys
    import types

    name = "imuflow_service_" + manifest.name.replace("-", "_")
    pkg = sys.modules.get(name)
    if pkg is None or list(getattr(pkg, "__path__", [])) != [str(manifest.folder)]:
        pkg = types.ModuleType(name, f"the {manifest.name} service folder")
        pkg.__path__ = [str(manifest.folder)]
        sys.modules[name] = pkg
    return name


def stage_class(manifest: Manifest):
    """The stage class a manifest names (``stage: module:Class``), or None."""
    if not manifest.stage:
        return None
    module, _, attr = manifest.stage.partition(":")
    return getattr(importlib.import_module(module), attr)


def param_checker(manifest: Manifest):
    """``params -> [(param, problem)]`` of a service: its stage's ``check``, else the
    manifest's ``check:`` function, else None."""
    cls = stage_class(manifest)
    if cls is not None and hasattr(cls, "check"):
        return cls.check
    return load_callable(manifest, manifest.check) if manifest.check else None


def load_callable(manifest: Manifest, target: str):
    """Import ``file.py:name`` of the service folder, or ``module:name``."""
    file_part, _, attr = target.partition(":")
    if manifest.folder is not None and file_part.endswith(".py"):
        path = manifest.folder / file_part
        if not path.is_file():
            raise ManifestError(f"{manifest.folder}: no {file_part}")
        module = importlib.import_module(f"{service_package(manifest)}.{path.stem}")
    else:
        module = importlib.import_module(file_part)
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ManifestError(f"{target}: no attribute {attr!r}") from None
