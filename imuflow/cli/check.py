"""``imuflow check FILE``: reject a bad graph before anything starts."""

from imuflow.cli.run import load_pipeline, parse_set


def register(sub):
    p = sub.add_parser("check", help="check a pipeline file without running it",
                       description="Checks services, params (type, range, choices), wiring "
                                   "(outputs exist, schemas agree, required inputs), ids and "
                                   "cycles. Each error names file, line, node and field. Exit 2 "
                                   "on any error.")
    p.add_argument("pipeline", nargs="?", default="pipeline.yaml")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE")
    p.set_defaults(func=main)


def main(args):
    pipe = load_pipeline(args.pipeline, parse_set(args.set))
    print(f"{args.pipeline}: ok — pipeline {pipe.name!r}, {len(pipe.nodes)} nodes")
    from imuflow.manifest import stage_class

    for n in pipe.nodes.values():
        wiring = ", ".join(f"{i} <- {s}/{o}" for i, (s, o) in n.inputs.items()) or "source"
        print(f"  {n.id:<10} {n.manifest.name:<16} {wiring}")
        describe = getattr(stage_class(n.manifest), "describe", None)
        if describe is not None:
            for line in describe(n.params):
                print(f"      {line}")
    return 0
