"""`pip install .` (a wheel, not editable) into a clean environment outside the checkout has the
built-in services, runs a pipeline of them, and runs the paper's experiment."""

import os
import site
import subprocess
import sys
import textwrap
import venv

import pytest

from conftest import REPO

pytestmark = pytest.mark.slow

PIPELINE = textwrap.dedent("""\
    name: wheel
    nodes:
      - id: sim
        service: source_sim
        params: {scenario: paper, duration_s: 20, seed: 3}
      - id: lpf
        service: prefilter
        inputs: {imu: sim/imu}
      - id: ins
        service: gnss_fusion
        inputs: {imu: lpf/imu, gnss: sim/gnss}
      - id: eval
        service: nav_eval
        inputs: {nav: ins/nav, truth: sim/truth}
    """)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A venv holding only the imuflow wheel; the pinned dependencies come from the test's
    environment through a path file (which does not carry the checkout's editable install)."""
    tmp = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        str(REPO), "-w", str(tmp / "dist")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (wheel,) = (tmp / "dist").glob("imuflow-*.whl")
    env_dir = tmp / "env"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    purelib = subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                      text=True).strip()
    deps = [p for p in site.getsitepackages() if p.endswith("site-packages")]
    with open(os.path.join(purelib, "deps.pth"), "w") as f:
        f.write("\n".join(deps) + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", purelib,
                        str(wheel)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    work = tmp / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return py, work, env


def imuflow(installed, *args, timeout=600):
    py, work, env = installed
    return subprocess.run([str(py), "-m", "imuflow", *args], cwd=work, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_the_wheel_not_the_checkout_is_imported(installed):
    py, work, env = installed
    where = subprocess.check_output([str(py), "-c", "import imuflow; print(imuflow.__file__)"], cwd=work,
                                    env=env, text=True).strip()
    assert str(REPO) not in where and "site-packages" in where


def test_the_installed_services_are_listed(installed):
    r = imuflow(installed, "services")
    assert r.returncode == 0, r.stderr
    for name in ("prefilter", "wavelet_denoise", "gnss_fusion", "source_sim", "nav_eval"):
        assert name in r.stdout


def test_a_pipeline_of_built_in_services_runs(installed):
    py, work, env = installed
    (work / "p.yaml").write_text(PIPELINE)
    r = imuflow(installed, "run", "p.yaml", "--no-rerun", "--quiet", "--out", "run")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (work / "run" / "nav_eval.json").exists()


def test_the_experiment_runs(installed):
    """The experiment from the wheel: its prior model and chains are package data. One flight
    (paper/B: the Allan prior's variant; paper/A would add the GNSS and heading diagnostics'
    flights, which read nothing more from the package)."""
    r = imuflow(installed, "experiment", "paper", "--seeds", "1", "--variants", "paper/B",
                "--no-paper-figures", "--workers", "1", "--quiet", "--out", "exp")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "paper/B" in (installed[1] / "exp" / "EXPERIMENT.md").read_text()
