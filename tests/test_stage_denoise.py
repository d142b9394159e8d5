"""The wavelet de-noising stage in-process (imuflow/stages/denoise.py): against the block
scheme written out with the offline de-noiser, batch boundaries, gaps, what it removed."""

import numpy as np
import pytest

from imuflow.imu import ImuSamples
from imuflow.stages import Denoise, ParamError, harness

from test_dsp_services import block_reference, close
from test_stage_prefilter import batches, imu, joined


def test_stream_of_batches_equals_the_block_scheme_at_the_same_times():
    s = imu(1500)
    run = harness.run(Denoise, batches(s, 23), {"hop": 64})
    t, y = joined(run)
    assert np.array_equal(t, s.t_ns)                # late, not shifted
    close(y, block_reference(s.x, 64))
    d = run.stage.denoiser
    assert run.report.info["latency_s"] == f"{d.steady_latency_samples / 100.0:.3f}"
    assert "db5 level 4" in run.report.info["summary"]


def test_what_it_removed_is_input_minus_output():
    s = imu(800)
    stage = Denoise.from_params({"hop": 32, "level": 3})
    out = stage.process(s)
    assert len(out) and np.allclose(stage.removed, s.x[:len(out)] - out.x)


def test_a_gap_restarts_the_blocks():
    a, b = imu(600), imu(600, t0=9_000_000_000, seed=5)
    s = ImuSamples(np.concatenate([a.t_ns, b.t_ns]), np.concatenate([a.gyro, b.gyro]),
                   np.concatenate([a.accel, b.accel]), rate_hz=100.0)
    run = harness.run(Denoise, [("imu", s)], {"hop": 64})
    _, y = joined(run)
    assert run.report.counters["denoiser_resets"] == 1
    close(y[:600], block_reference(a.x, 64))
    close(y[600:], block_reference(b.x, 64))


@pytest.mark.parametrize("params, field", [({"wavelet": "db99"}, "wavelet"), ({"hop": 24}, "hop")])
def test_params_it_cannot_use_name_the_param(params, field):
    with pytest.raises(ParamError) as e:
        Denoise.from_params(params)
    assert e.value.field == field
    assert list(Denoise.check(params)) == [(field, e.value.message)]
