"""pipelines/vibration-1khz.yaml (issue 15): the sensor-rate simulation -> spectrum ->
decimate -> prefilter with a dynamic notch -> decimate -> INS validates with `imuflow check`, each node's
design stated."""

import subprocess
import sys

from conftest import REPO


def test_the_vibration_pipeline_validates():
    r = subprocess.run([sys.executable, "-m", "imuflow", "check",
                        str(REPO / "pipelines" / "vibration-1khz.yaml")],
                       cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    assert "ok" in out and "9 nodes" in out
    assert "lpf        prefilter        imu <- dec/imu, rotor <- sim/rotor, peaks <- spec/peaks" in out
    assert "by 2 to 500 Hz through remez/linear low-pass 200/250 Hz at 1000 Hz" in out
    assert "ins        gnss_fusion      imu <- out/imu, gnss <- sim/gnss" in out
    assert "dynamic notch: 1 line(s) x 1 harmonic(s), Q 5, 50-240 Hz" in out
