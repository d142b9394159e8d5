"""The README's formats table, row by row: every verb it says reads a format reads a file of
it (the real logs of ../shared/data, the repository's recordings, bags written here by
rosbags), and every writer it names writes a file the readers take as that format."""

import re
import shutil

import numpy as np
import pytest

from conftest import REPO, SHARED_DATA
from imuflow.cli import main
from imuflow.io.mcap_io import iter_messages
from imuflow.io.readers import detect_format, open_log

from bag_helpers import write_bag


def table_rows():
    text = (REPO / "README.md").read_text()
    block = text[text.index("| format | read by | written by |"):].split("\n\n")[0]
    rows = {}
    for line in block.splitlines()[2:]:
        fmt, read, write = [c.strip() for c in line.strip("|").split("|")]
        split = [w.strip().replace("`", "") for w in re.split(r",\s*", read)]
        rows[fmt.replace("`", "")] = (split, [w.strip().replace("`", "") for w in re.split(r",\s*", write)
                             if w.strip() != "-"])
    return rows


ROWS = table_rows()


def sample(fmt, tmp_path):
    """A file of the row's format: (path, extra args per verb)."""
    data = {"MAVLink telemetry log (.tlog)": SHARED_DATA / "mavlink" / "vtol-quadplane-sitl.tlog",
            "ArduPilot DataFlash log (.bin)": SHARED_DATA / "ardupilot" / "test.BIN",
            "PX4 ULog (.ulg)": SHARED_DATA / "px4" / "sample_log_small.ulg"}
    if fmt in data:
        if not data[fmt].is_file():
            pytest.skip(f"shared log absent: {data[fmt]} (a fresh clone has no ../shared/data)")
        extra = {"filter": ["--passband-hz", "0.5", "--stopband-hz", "1.5"]} \
            if "tlog" in fmt else {}
        return data[fmt], extra
    if fmt.startswith("imuflow MCAP"):
        return REPO / "recordings" / "paper-flight" / "topics.mcap", {}
    if fmt.startswith("ROS 2 MCAP"):
        return REPO / "recordings" / "paper-flight-ros2" / "imu_gnss_60s.mcap", {}
    if fmt.startswith("ROS 2 bag folder"):
        return write_bag(tmp_path / "bag", "mcap", n=2000)[0], {}
    if fmt.startswith("ROS 2 SQLite"):
        folder = write_bag(tmp_path / "bag", "sqlite3", n=2000)[0]
        lone = tmp_path / "lone.db3"
        shutil.copy(next(folder.glob("*.db3")), lone)
        return lone, {}
    if fmt.startswith("CSV"):
        rng = np.random.default_rng(1)
        path = tmp_path / "imu.tsv"
        np.savetxt(path, np.column_stack([np.arange(3000) * 0.01, rng.normal(0, 0.01, (3000, 6))]),
                   delimiter="\t", header="t\tgx\tgy\tgz\tax\tay\taz", comments="")
        return path, {}
    raise AssertionError(f"no sample for the README row {fmt!r}")


def run_verb(verb, path, extra, tmp_path, capsys):
    from imuflow import stages

    out = tmp_path / f"out_{verb}"
    argv = {"info": ["info", str(path)],
            "allan": ["allan", str(path), "--quiet"],
            "spectrum": ["spectrum", str(path), "--quiet"],
            "filter": ["filter", str(path), f"{out}.mcap", "--quiet"],
            "denoise": ["denoise", str(path), f"{out}.mcap", "--quiet"],
            "export": ["export", "mcap", str(path), f"{out}.mcap"],
            "replay": ["replay", str(path), "--describe"]}.get(verb)
    if argv is not None:
        code = main(argv + extra.get(verb, []))
        assert code == 0, (verb, capsys.readouterr().err)
        return
    source = {"source_mcap": ("McapReplay", "path"), "source_mavlink": ("MavlinkSource", "url"),
              "source_ulog": ("UlogSource", "path")}[verb]
    run = stages.harness.run_source(getattr(stages, source[0]), {source[1]: str(path)})
    assert any(len(v) for v in run.outputs.get("imu", [])), verb


@pytest.mark.parametrize("fmt", list(ROWS))
def test_every_verb_the_table_names_reads_the_format(fmt, tmp_path, capsys):
    path, extra = sample(fmt, tmp_path)
    readers, _ = ROWS[fmt]
    assert readers
    for verb in readers:
        run_verb(verb, path, extra, tmp_path, capsys)


def is_format(path, fmt):
    assert path.exists(), path
    kind = detect_format(path)
    if fmt.startswith("imuflow MCAP"):
        assert kind == "mcap" and {e for _, _, e, _, _, _ in iter_messages(path)} == {"protobuf"}
    elif fmt.startswith("ROS 2 MCAP"):
        assert kind == "mcap" and {e for _, _, e, _, _, _ in iter_messages(path)} == {"cdr"}
    elif fmt.startswith("ROS 2 bag folder"):
        assert kind == "rosbag2" and path.is_dir()
    elif fmt.startswith("CSV"):
        assert kind == "csv"
    r = open_log(path)
    assert sum(len(v) for v in r.imu()) > 0


@pytest.mark.parametrize("fmt", [f for f, (_, w) in ROWS.items() if w])
def test_every_writer_the_table_names_writes_the_format(fmt, tmp_path, capsys, pipeline_run):
    src = REPO / "recordings" / "paper-flight-ros2" / "imu_gnss_60s.mcap"
    for writer in ROWS[fmt][1]:
        out = tmp_path / writer.replace(" ", "_").replace("(", "").replace(")", "")
        if writer == "simulate":
            argv = ["simulate", "-o", f"{out}.mcap", "--scenario", "static", "--duration", "5",
                    "--no-gnss", "--quiet"]
        elif writer in ("filter", "denoise"):
            argv = [writer, str(src), f"{out}.mcap", "--quiet"]
        elif writer == "export mcap":
            argv = ["export", "mcap", str(src), f"{out}.mcap"]
        elif writer == "export ros2 (OUT.mcap)":
            argv = ["export", "ros2", str(REPO / "recordings" / "paper-flight" / "topics.mcap"),
                    f"{out}.mcap"]
        elif writer == "export ros2 (OUT folder)":
            argv = ["export", "ros2", str(src), str(out)]
        elif writer == "export csv":
            argv = ["export", "csv", str(src), f"{out}.csv"]
        elif writer == "run (record:)":
            run = pipeline_run({"name": "w", "rerun": {"enabled": False},
                                "record": {"path": "run/topics.mcap"},
                                "nodes": [{"id": "synth", "service": "source_synth",
                                           "params": {"duration_s": 1, "realtime": False}}]})
            with run:
                assert run.wait()[0] == 0
            is_format(run.tmp / "run" / "topics.mcap", fmt)
            continue
        else:
            raise AssertionError(f"the README names a writer the test does not know: {writer}")
        assert main(argv) == 0, (writer, capsys.readouterr().err)
        made = out if writer.endswith("folder)") else \
            out.with_name(out.name + (".csv" if "csv" in writer else ".mcap"))
        is_format(made, fmt)


@pytest.mark.parametrize("rel, batch", [("recordings/paper-flight/topics.mcap", 100),
                                        ("recordings/paper-flight-ros2/imu_gnss_60s.mcap", 1)])
def test_an_mcap_says_how_many_imu_samples_it_holds_before_it_is_read(rel, batch):
    """The progress bars' total (Progress): imuflow batches counted as the first one's size
    times their number (within one batch of what is read), ROS 2 Imu messages exactly."""
    log = open_log(REPO / rel)
    estimate = log.estimate_samples()
    read = sum(len(s) for s in log.imu())
    assert read > 0
    if batch == 1:
        assert estimate == read
    else:
        assert 0 <= estimate - read < batch, (estimate, read)
