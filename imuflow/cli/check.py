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
    p.add_argument("--plugin-code", action="store_true",
                   help="also import the code of service folders outside services/ to run their "
                        "own parameter checks (a pipeline file can name any folder: without "
                        "this flag check reads their service.yaml only)")
    p.set_defaults(func=main)


def main(args):
    pipe = load_pipeline(args.pipeline, parse_set(args.set), plugin_code=args.plugin_code)
    print(f"{args.pipeline}: ok — pipeline {pipe.name!r}, {len(pipe.nodes)} nodes")
    if pipe.fleet is not None:
        f = pipe.fleet
        print(f"  fleet {pipe.name}: {len(f.vehicles)} vehicle(s) {', '.join(f.vehicles)}; "
              f"per vehicle: {', '.join(f.per_vehicle)} (ids VEHICLE.NODE, keys "
              f"imuflow/{pipe.name}/VEHICLE/NODE/OUTPUT)")
    from imuflow.manifest import is_plugin_folder, stage_class

    for n in pipe.nodes.values():
        wiring = ", ".join(f"{i} <- {s}/{o}" for i, (s, o) in n.inputs.items()) or "source"
        host = f" [{pipe.host_of(n.id)}]" if pipe.hosts else ""
        print(f"  {n.id:<10} {n.manifest.name:<16} {wiring}{host}")
        for i, (s, o) in n.inputs.items():
            if pipe.hosts and pipe.host_of(s) != pipe.host_of(n.id) or n.qos.get(i):
                print(f"      {i}: {pipe.edge_qos(n.id, i).text()}")
        if is_plugin_folder(n.manifest) and not args.plugin_code:
            if n.id in pipe.unchecked:
                print(f"      its folder's own parameter check not run (plugin code, "
                      f"{n.manifest.folder}): --plugin-code runs it")
            continue
        describe = getattr(stage_class(n.manifest), "describe", None)
        if describe is not None:
            for line in describe(n.params):
                print(f"      {line}")
    from imuflow.runtime import deploy

    for h in pipe.hosts.values():
        ends = ", ".join([*(f"listen {e}" for e in h.listen), *(f"connect {e}" for e in h.connect)])
        print(f"  host {h.name}: {', '.join(h.nodes)}" + (f"; {ends}" if ends else "") +
              ("; tls" if h.tls else "") + ("; auth" if h.auth else ""))
        for w in deploy.warnings(pipe, h.name):
            print(f"      warning: {w}")
    return 0
