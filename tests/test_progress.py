"""The progress bar of long work (imuflow/progress.py), as a log file gets it (stderr not a
terminal): a line per 10 % of a known total; done and rate, never 'nan s left', without one."""

from imuflow import progress
from imuflow.progress import Progress


def test_a_known_total_gives_a_line_every_ten_percent(capsys):
    bar = Progress(1000, "samples", "allan")
    for _ in range(100):
        bar.update(10)
    bar.close()
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 12, err        # 0 %, 10 %, ..., 100 %, and the closing line
    assert err[-2].startswith("allan [") and "100.0% 1,000/1,000 samples" in err[-2]
    assert err[-1].startswith("allan done: 1,000 samples in")


def test_an_unknown_total_says_so_and_what_is_done(capsys, monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])
    bar = Progress(0, "samples", "allan")
    for _ in range(30):               # 30 updates of 1000, 1 s apart
        clock[0] += 1.0
        bar.update(1000)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3, err         # the first, then every UNKNOWN_TOTAL_EVERY_S (10 s)
    assert err[0] == "allan: 1,000 samples so far (total not known), 1,000 samples/s"
    assert all("nan" not in line and "%" not in line for line in err), err
