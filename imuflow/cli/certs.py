"""``imuflow certs FOLDER --host NAME=ADDR[,ADDR...]``: a small certificate authority,
per-host certificates and passwords for the links between hosts (docs/DEPLOY.md)."""

import re

from imuflow.cli import UserError

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


def register(sub):
    p = sub.add_parser("certs", help="make a certificate authority and per-host certificates",
                       description="Writes ca.pem/ca.key (reused if the folder has them), and "
                                   "per host NAME.pem, NAME.key, NAME.password, and users.txt "
                                   "(the routers' password dictionary). The certificate's common "
                                   "name is the host's name (access control matches it); the "
                                   "addresses given are its subject alternative names (the side "
                                   "that connects checks the one it dialled).")
    p.add_argument("folder", help="folder of the certificates (made if missing)")
    p.add_argument("--host", action="append", required=True, metavar="NAME[=ADDR,...]",
                   help="a host of the pipeline and the addresses / DNS names it is reached at "
                        "(repeatable)")
    p.add_argument("--days", type=int, default=825, help="validity of the host certificates")
    p.set_defaults(func=main)


def main(args):
    hosts = {}
    for item in args.host:
        name, _, addrs = item.partition("=")
        if not _NAME.match(name):
            raise UserError(f"--host {item!r}: a host name starts with a letter and holds only "
                            "letters, digits, - and _ (the name under hosts: in the pipeline)")
        hosts[name] = [a for a in addrs.split(",") if a]
    if not 0 < args.days < 100_000:
        raise UserError(f"--days takes a number of days above 0, got {args.days}")
    from imuflow.runtime import certs

    try:
        written = certs.make(args.folder, hosts, args.days)
    except OSError as e:
        raise UserError(f"{args.folder}: {e.strerror or e}") from None
    for path in written:
        print(path)
    print("copy to each host: ca.pem, its NAME.pem, NAME.key, NAME.password and users.txt; "
          "keep ca.key where certificates are made")
    return 0
