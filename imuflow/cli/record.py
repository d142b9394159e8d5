"""``imuflow record PIPELINE -o OUT.mcap``: record a running pipeline's topics."""

import fnmatch
import os
import tempfile
from pathlib import Path

from imuflow.cli import UserError


def register(sub):
    p = sub.add_parser("record", help="record topics of a running pipeline to MCAP",
                       description="Joins the Zenoh network of a running pipeline (its router "
                                   "endpoint from --connect or the newest run folder) and records "
                                   "the outputs of the pipeline file's nodes that match --topics, "
                                   "until Ctrl-C or until every recorded stream has ended.")
    p.add_argument("pipeline", help="the pipeline file of the running pipeline (for topics and schemas)")
    p.add_argument("-o", "--output", required=True, help="MCAP file to write")
    p.add_argument("--topics", nargs="*", default=["**"], help="node/output patterns (default: all)")
    p.add_argument("--connect", help="Zenoh endpoint of the running pipeline's router")
    p.set_defaults(func=main)


def main(args):
    from imuflow.cli.run import load_pipeline
    from imuflow.cli.status import join, live_nodes, newest_endpoint
    from imuflow.runtime.graph import NodeSpec
    from imuflow.manifest import resolve
    from imuflow.runtime.runner import Runner

    pipe = load_pipeline(args.pipeline)
    session = join(args)            # a running pipeline is there, or one clear message
    try:
        if not live_nodes(session, pipe.name):
            raise UserError(f"no pipeline {pipe.name!r} running: no live node answered")
    finally:
        session.close()
    endpoint = args.connect or newest_endpoint()[0]
    inputs = {f"{n.id}.{o}": (n.id, o) for n in pipe.nodes.values() for o in n.manifest.outputs
              if any(p == "**" or fnmatch.fnmatch(f"{n.id}/{o}", p) for p in args.topics)}
    if not inputs:
        raise UserError(f"no output of {args.pipeline} matches {args.topics}")
    manifest = resolve("recorder")
    params = dict(manifest.defaults(), path=str(Path(args.output).resolve()))
    schemas = {f"{n.id}.{o}": n.manifest.outputs[o].schema for n in pipe.nodes.values()
               for o in n.manifest.outputs}
    # the recorded nodes run elsewhere; only the recorder runs here, under an id of its own
    # (the pipeline's own recorder is called "record": its status would be taken for ours)
    rid = f"record-cli-{os.getpid()}"
    pipe.nodes = {rid: NodeSpec(rid, "recorder", manifest, params, inputs,
                                restart="never", input_schemas=schemas)}
    pipe.zenoh = {"router": False, "connect": [endpoint]}
    pipe.record = None
    with tempfile.TemporaryDirectory() as tmp:
        return Runner(pipe, out_dir=str(Path(tmp) / "run"), rerun_mode="off").run()
