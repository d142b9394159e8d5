"""``imuflow services [NAME]``: the built-in services and their manifests."""

from imuflow.cli import UserError


def register(sub):
    p = sub.add_parser("services", help="list the built-in services, or show one's inputs, "
                                        "outputs and params")
    p.add_argument("name", nargs="?")
    p.set_defaults(func=main)


def main(args):
    from imuflow.manifest import ManifestError, builtin_services, resolve

    if not args.name:
        for name in builtin_services():
            print(f"{name:<18} {resolve(name).summary}")
        return 0
    try:
        m = resolve(args.name)
    except ManifestError as e:
        raise UserError(str(e)) from None
    print(f"{m.name}: {m.summary}\n")
    for title, ports in (("inputs", m.inputs), ("outputs", m.outputs)):
        print(f"{title}:" + ("" if ports else " none"))
        for p in ports.values():
            req = "" if p.required or title == "outputs" else " (optional)"
            print(f"  {p.name:<12} {p.schema:<11}{req} {p.help}")
    print("params:" + ("" if m.params else " none"))
    for p in m.params.values():
        print(f"  {p.name:<16} {p.accepted():<28} default {p.default!r}: {p.help}")
    if m.example:
        print("\nexample:\n" + m.example)
    return 0
