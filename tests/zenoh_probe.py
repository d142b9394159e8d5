"""A Zenoh client run inside a test's network namespace (tests/test_deploy.py): opens a session
with the credentials given, subscribes to everything it names, puts forged bytes on the keys
it names until a stop file appears, and prints what happened as JSON."""

import json
import sys
import time
from pathlib import Path

from imuflow.runtime import transport


def main(spec_json: str) -> None:
    spec = json.loads(spec_json)
    out = {"opened": False, "error": "", "received": {}, "puts": 0}
    try:
        session = transport.open_session(spec.get("mode", "client"), spec["connect"], [],
                                         spec.get("extra") or {})
    except Exception as e:           # refused: the expected end for a client without credentials
        out["error"] = str(e)
        print(json.dumps(out), flush=True)
        return
    out["opened"] = True
    got = out["received"]

    def on_sample(sample):
        key = str(sample.key_expr)
        got[key] = got.get(key, 0) + 1

    import zenoh

    # only what comes from elsewhere: a session also gets its own puts
    subs = [session.declare_subscriber(k, on_sample, allowed_origin=zenoh.Locality.REMOTE)
            for k in spec.get("subscribe", [])]
    Path(spec["ready"]).write_text("ready")
    stop = Path(spec["stop"])
    deadline = time.monotonic() + spec.get("timeout_s", 120)
    while not stop.exists() and time.monotonic() < deadline:
        for k in spec.get("publish", []):
            session.put(k, b"forged by the probe")
            out["puts"] += 1
        time.sleep(0.05)
    for s in subs:
        s.undeclare()
    session.close()
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
