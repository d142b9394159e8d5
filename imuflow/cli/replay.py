"""``imuflow replay FILE``: put a recording back on Zenoh as ``ros2 bag play`` plays a bag:
each topic on its recorded key (or a remap), only some topics, a paused start and steps, a
clock; ``imuflow replay --send CMD`` controls a running replay."""

import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from imuflow.cli import UserError

SEND = ("pause", "resume", "toggle", "step", "state")
KEYS_HELP = ("keys while playing (a line each): Enter = step one message, p = pause/resume, "
             "s N = step N messages, q = stop")


def register(sub):
    p = sub.add_parser("replay", help="replay a recording (MCAP, ROS 2 bag) onto Zenoh, as "
                                      "ros2 bag play",
                       description="Replays every recorded imuflow topic on its original key (so "
                                   "that `imuflow run PIPELINE --only ...` nodes receive it), and "
                                   "the chosen IMU/GNSS/truth topics (also ROS 2 Imu/NavSatFix) on "
                                   "imuflow/<pipeline>/replay/{imu,gnss,truth}; IMU arrival times "
                                   "are the replay's wall clock. Reads imuflow MCAP recordings "
                                   "and ROS 2 bags (.mcap, a bag folder with metadata.yaml, "
                                   ".db3). As ros2 bag play: --topics, --remap, --start-paused "
                                   "with steps, --clock. " + KEYS_HELP + " (when stdin is a "
                                   "terminal); or from another shell: imuflow replay --send "
                                   "step|pause|resume|toggle|state.")
    p.add_argument("file", nargs="?", help="MCAP file, ROS 2 bag folder or .db3")
    p.add_argument("--speed", type=float, default=1.0,
                   help="1 real time (default), 2 twice as fast, 0 as fast as subscribers take it")
    p.add_argument("--start", type=float, default=0.0, help="start offset, s")
    p.add_argument("--end", type=float, default=0.0, help="end offset, s (0: the end)")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="replay only these recorded topics (default: all)")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                   help="republish the recorded topic FROM on the key TO (repeatable)")
    p.add_argument("--start-paused", action="store_true",
                   help="start paused: step or resume with the keys or imuflow replay --send")
    p.add_argument("--clock", type=float, default=0.0, metavar="HZ",
                   help="publish the replay's clock (the recording's time reached) on "
                        "imuflow/<pipeline>/replay/clock HZ times a second")
    p.add_argument("--keys", action=__import__("argparse").BooleanOptionalAction, default=None,
                   help="read control keys from stdin (default: when stdin is a terminal)")
    p.add_argument("--pipeline", default="replay", help="pipeline name for the replay keys")
    p.add_argument("--out", default="recordings/runs/{run}", metavar="DIR",
                   help="run folder (logs, router.json for imuflow status / topic / replay "
                        "--send; default: recordings/runs/{run})")
    p.add_argument("--zenoh-listen", default=None, metavar="ENDPOINT",
                   help="router endpoint others connect to (default: a free loopback port)")
    p.add_argument("--describe", action="store_true", help="print what would be replayed and exit")
    p.add_argument("--send", metavar="CMD", nargs="+",
                   help="control a running replay: pause, resume, toggle, step [N], state")
    p.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help="with --send: the replay's router (default: the newest run folder's)")
    p.set_defaults(func=main)


def main(args):
    if args.send:
        return send(args)
    if not args.file:
        raise UserError("give the recording to replay (or --send CMD to a running replay)")
    from imuflow.io.replay import ReplayError, ReplayPlan

    try:
        plan = ReplayPlan.from_file(args.file, topics=args.topics, remap=args.remap)
    except ReplayError as e:
        raise UserError(str(e)) from None
    print("\n".join(plan.describe()))
    if args.describe:
        return 0
    if args.clock < 0:
        raise UserError(f"--clock: got {args.clock:g}, accepted a rate >= 0 Hz")
    from imuflow.cli.run import load_pipeline
    from imuflow.runtime.runner import Runner

    params = {"path": str(Path(args.file).resolve()), "speed": args.speed, "start_s": args.start,
              "end_s": args.end, "loop": args.loop, "republish": True,
              "topics": list(args.topics or []), "remap": list(args.remap),
              "start_paused": args.start_paused, "clock_hz": args.clock}
    pipe = {"name": args.pipeline, "rerun": {"enabled": False},
            "nodes": [{"id": "replay", "service": "source_mcap", "params": params}]}
    if args.zenoh_listen:
        pipe["zenoh"] = {"listen": [args.zenoh_listen]}
    keys = sys.stdin.isatty() if args.keys is None else args.keys
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "replay.yaml"
        path.write_text(yaml.safe_dump(pipe))
        runner = Runner(load_pipeline(path), out_dir=args.out, rerun_mode="off")
        if keys:
            print(KEYS_HELP)
            threading.Thread(target=_keys, args=(runner, args.pipeline), daemon=True).start()
        return runner.run()


def _query(session, pipeline: str, command: str, timeout: float = 3.0) -> dict | None:
    from imuflow.runtime import transport

    key = transport.control_key(pipeline, "replay", "play")
    for reply in session.get(key, payload=command, timeout=timeout):
        if reply.ok:
            return json.loads(reply.ok.payload.to_string())
    return None


def send(args):
    """``--send``: one command to a running replay; prints its state."""
    from imuflow.cli.status import join

    words = list(args.send)
    if words[0] not in SEND or (words[0] == "step" and len(words) > 1 and not words[1].isdigit()):
        raise UserError(f"--send {' '.join(words)}: accepted {', '.join(SEND)} (step N: N "
                        f"messages)")
    session = join(args)
    try:
        state = _query(session, args.pipeline, " ".join(words))
    finally:
        session.close()
    if state is None:
        raise UserError(f"no replay answers on pipeline {args.pipeline!r} (start one with "
                        f"imuflow replay FILE, or give --pipeline / --connect)")
    print(json.dumps(state))
    return 0


def _keys(runner, pipeline: str) -> None:
    """Read control lines from stdin and send them to the replay node (see KEYS_HELP)."""
    from imuflow.runtime import transport

    router = runner.run_dir / "router.json"
    while not router.exists():
        time.sleep(0.1)
    session = transport.open_session("client", [json.loads(router.read_text())["endpoint"]])
    for line in sys.stdin:
        words = line.split()
        if not words:
            command = "step"
        elif words[0] in ("p", "toggle"):
            command = "toggle"
        elif words[0] == "s" and len(words) > 1 and words[1].isdigit():
            command = f"step {words[1]}"
        elif words[0] == "q":
            runner.stop_requested = max(runner.stop_requested, 1)
            break
        else:
            print(KEYS_HELP, file=sys.stderr)
            continue
        state = _query(session, pipeline, command)
        if state is not None:
            t = state.get("clock_ns")
            pending = state.get("pending_steps")
            print(f"{'paused' if state['paused'] else 'playing'}; {state['messages']} messages "
                  f"sent" + (f", {pending} more to step" if pending else "")
                  + (f"; at {t / 1e9:.3f} s" if t else ""))
    session.close()
