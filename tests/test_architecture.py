"""The layers of ARCHITECTURE.md hold: which package may import which, no import cycles,
services are adapters. Read from the source (ast), nothing imported."""

import ast
from collections import defaultdict
from pathlib import Path

from conftest import REPO

PKG = REPO / "imuflow"

# layer -> the imuflow layers it may import (besides itself); see ARCHITECTURE.md
ALLOWED = {
    "base": set(),                                   # units, errors, imu, progress, jsontext, v1
    "msg.low": {"base"},                             # msg.codec, msg.flags
    "library": {"base", "msg.low"},                  # dsp, allan, ins, sim, paper
    "msg": {"base", "msg.low", "library"},           # the adapters
    "io": {"base", "msg.low", "library", "msg"},
    "manifest": {"base", "msg.low"},
    "stages": {"base", "msg.low", "library", "io", "manifest"},
    "runtime": {"base", "msg.low", "library", "msg", "io", "manifest"},
    "experiment": {"base", "msg.low", "library", "msg", "io", "manifest", "stages", "runtime"},
    "cli": {"base", "msg.low", "library", "msg", "io", "manifest", "stages", "runtime", "experiment"},
}
THIRD_PARTY_FORBIDDEN = {"library": {"zenoh", "rerun", "mcap"}, "stages": {"zenoh", "rerun"},
                         "msg": {"zenoh", "rerun"}, "io": {"zenoh", "rerun"}}


def layer(module: str) -> str:
    parts = module.split(".")[1:]
    if parts[:1] == ["__main__"]:
        return "cli"
    if not parts or parts[0] in ("units", "errors", "imu", "progress", "jsontext", "v1"):
        return "base"
    if parts[0] == "msg":
        return "msg.low" if len(parts) > 1 and parts[1] in ("codec", "flags") or len(parts) == 1 else "msg"
    if parts[0] in ("dsp", "allan", "ins", "sim", "paper"):
        return "library"
    return parts[0]


def modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(REPO).with_suffix("")
        if rel.parts[1] in ("services", "pipelines", "recordings"):
            continue                                  # links to the top-level folders
        name = ".".join(rel.parts).removesuffix(".__init__")
        yield name, path


def _runtime_nodes(tree):
    """Every node that runs: imports under ``if TYPE_CHECKING:`` are for annotations only."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        yield node
        todo.extend(ast.iter_child_nodes(node))


def imports(path: Path, name: str):
    """The imuflow and third-party modules ``path`` imports (at any depth, lazily or not)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in _runtime_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            yield module
            yield from (f"{module}.{a.name}" for a in node.names)


def test_each_layer_imports_only_the_layers_below_it():
    bad = []
    for name, path in modules():
        mine = layer(name)
        for imp in set(imports(path, name)):
            top = imp.split(".")[0]
            if top == "imuflow":
                other = layer(imp)
                if other != mine and other not in ALLOWED[mine] and imp != "imuflow":
                    bad.append(f"{name} ({mine}) imports {imp} ({other})")
            elif top in THIRD_PARTY_FORBIDDEN.get(mine, ()):
                bad.append(f"{name} ({mine}) imports {top}")
    assert not bad, "\n".join(sorted(bad))


def test_no_import_cycles_between_modules():
    names = dict(modules())
    graph = defaultdict(set)
    for name, path in names.items():
        for imp in imports(path, name):
            while imp and imp not in names:
                imp = imp.rpartition(".")[0]
            if imp and imp != name and not name.startswith(imp + "."):
                graph[name].add(imp)
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in graph[n]:
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in names:
        if n not in state:
            visit(n)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_services_are_adapters_around_a_stage():
    """A built-in service folder holds its manifest, a short adapter and its Rerun views; the
    adapter imports a stage and message adapters, no algorithm module."""
    for folder in sorted((REPO / "services").iterdir()):
        node = folder / "node.py"
        if not node.is_file():
            continue
        lines = len(node.read_text().splitlines())
        assert lines <= 80, f"{node}: {lines} lines; the logic belongs in imuflow/stages"
        for imp in imports(node, f"imuflow_service_{folder.name}.node"):
            assert not imp.startswith(("imuflow.dsp", "imuflow.allan", "imuflow.ins.ekf",
                                       "imuflow.sim")), f"{node} imports {imp}"
