"""``imuflow run [pipeline.yaml]``: run a pipeline to its end."""

import os
import sys
from pathlib import Path

from imuflow.cli import UserError


def parse_set(values):
    """``--set node.param=value`` (value parsed as YAML) -> {node: {param: value}}."""
    import yaml

    out = {}
    for item in values or []:
        key, sep, value = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot:
            raise UserError(f"--set takes NODE.PARAM=VALUE, got {item!r}")
        try:
            out.setdefault(node, {})[param] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise UserError(f"--set {item!r}: the value is not a YAML value "
                            f"({getattr(e, 'problem', None) or e})") from None
    return out


def load_pipeline(path, overrides=None, only=None, plugin_code=False, host=None):
    """The checked pipeline, or a UserError listing its problems; ``plugin_code``: also run the
    parameter checks of service folders outside ``services/`` (their code)."""
    from imuflow.runtime.graph import PipelineError, load

    try:
        return load(path, overrides, only, plugin_code, host)
    except PipelineError as e:
        raise UserError(f"{len(e.errors)} problem(s) in the pipeline:\n" + str(e)) from None


def _last_error_line(runner, nid: str) -> str:
    """The last ERROR line of a node's log (its final status may not have reached the
    runner before the process ended)."""
    try:
        lines = (runner.run_dir / "logs" / f"{nid}.log").read_text(errors="replace").splitlines()
    except OSError:
        return "see its log"
    errors = [ln.split(" ERROR ", 1)[1] for ln in lines if " ERROR " in ln]
    return errors[-1].split(": ", 1)[-1] if errors else f"see {runner.run_dir / 'logs' / (nid + '.log')}"


def register(sub):
    p = sub.add_parser("run", help="run a pipeline (default: ./pipeline.yaml)",
                       description="Check the graph, host a Zenoh router on loopback, start every "
                                   "node as a process, supervise them, and end when every source "
                                   "has finished and every node has drained. Ctrl-C stops the "
                                   "sources first, drains, then closes recorders and Rerun files.")
    p.add_argument("pipeline", nargs="?", default="pipeline.yaml", help="pipeline file")
    p.add_argument("--only", help="run only these nodes (comma separated); the others are "
                                  "expected on the shared Zenoh network")
    p.add_argument("--host", help="run this host's part of a pipeline with hosts: (its nodes, "
                                  "its router listening and connecting where the file says; "
                                  "docs/DEPLOY.md)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE",
                   help="override a node parameter (repeatable)")
    p.add_argument("--out", help="run folder (default from the pipeline's rerun.save, "
                                 "recordings/runs/{run})")
    p.add_argument("--viewer", action="store_true", help="spawn the Rerun viewer and stream to it")
    p.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer "
                                                    "(e.g. rerun+http://127.0.0.1:9876/proxy)")
    p.add_argument("--no-rerun", action="store_true", help="no Rerun logging")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.add_argument("--run-id", help="recording id (default: time-name-pid)")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="stop the whole run after S seconds of wall-clock time and count it as "
                        "failed (default: the pipeline's timeout_s, else none)")
    p.set_defaults(func=main)


def main(args):
    if not Path(args.pipeline).exists():
        raise UserError(f"{args.pipeline}: no such pipeline file")
    if args.timeout is not None and not (args.timeout > 0 and args.timeout < float("inf")):
        raise UserError(f"--timeout takes a number of seconds above 0, got {args.timeout:g}")
    only = [s for s in args.only.split(",") if s] if args.only else None
    pipe = load_pipeline(args.pipeline, parse_set(args.set), only, plugin_code=True,
                         host=args.host)
    from imuflow.runtime.runner import Runner

    if args.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print("imuflow: --viewer needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set): "
              "saving the recording instead; open it with `rerun FILE`, or stream to a viewer "
              "elsewhere with --connect URL", file=sys.stderr)
        args.viewer = False
    mode = "off" if args.no_rerun else "spawn" if args.viewer else "connect" if args.connect else None
    runner = Runner(pipe, out_dir=args.out, rerun_mode=mode, rerun_url=args.connect,
                    console=not args.quiet, run_id=args.run_id, quiet=args.quiet,
                    timeout_s=args.timeout)
    code = runner.run()
    if args.quiet:
        s = runner.summary
        print(f"{'ok' if code == 0 else 'FAILED'}: {s['pipeline']} in {s['wall_s']:.1f} s; "
              f"{s['rrd'] or ''} {s['mcap'] or ''}".strip())
        for nid, node in s["nodes"].items():
            if node["state"] == "failed":
                print(f"  {nid} failed: {node.get('last_error') or _last_error_line(runner, nid)}")
    sys.stdout.flush()
    return code
