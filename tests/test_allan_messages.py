"""Allan results <-> the AllanModel message (imuflow/msg/allan.py): a model survives the
message unchanged."""

import json
import math

from imuflow.io.allan_model import load_model_json
from imuflow.msg.allan import model_dict, model_fields
from imuflow.msg.codec import codec
from imuflow.v1.common_pb2 import Header

TERMS = ("Q", "N", "B", "K", "R")


def term(name, value, valid=True):
    return {"name": name, "value": value, "lo": None if value is None else 0.5 * value,
            "hi": None if value is None else 2.0 * value, "unit": "rad/sqrt(s)",
            "tau_min_s": 0.1, "tau_max_s": 100.0, "valid": valid}


def test_model_survives_the_message(tmp_path):
    d = {"sensor_time_ns": 123, "n_samples": 1000, "fs_hz": 100.0, "static": True,
         "confidence": 0.6827, "warnings": ["short record"],
         "axes": [{"axis": ax, "tau_s": [0.1, 1.0], "adev": [1e-3, None],
                   "adev_lo": [9e-4, None], "adev_hi": [1.1e-3, None],
                   "terms": {t: term(t, None if t == "R" else 10.0 ** -(i + 2), t != "R")
                             for i, t in enumerate(TERMS)}}
                  for ax in ("gyro_x", "accel_z")]}
    path = tmp_path / "model.json"
    path.write_text(json.dumps(d))
    c = codec("AllanModel")
    msg = c.decode(c.encode(Header(), model_fields(load_model_json(path), "imu")))
    back = model_dict(msg.fields)
    assert back == d
    assert math.isnan(msg.fields.axes[0].r.value) and not msg.fields.axes[0].r.valid
