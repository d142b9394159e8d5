"""Allan model files: the JSON that ``imuflow allan RECORD --json FILE`` writes.

The content is :meth:`imuflow.allan.result.AllanResult.to_dict` (optionally under a
``"result"`` key); :mod:`imuflow.msg.allan` turns it into an ``AllanModel`` message.
"""

from __future__ import annotations

import json
from pathlib import Path

from imuflow.errors import UserInputError


def load_model_json(path: str | Path) -> dict:
    """Read a model written by ``imuflow allan --json`` (or ``AllanResult.to_json``)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserInputError(f"{path}: no such Allan model file (make one with "
                             "`imuflow allan RECORD --json FILE`)") from None
    except json.JSONDecodeError as e:
        raise UserInputError(f"{path}: not JSON ({e})") from None
    d = d.get("result", d)
    if "axes" not in d:
        raise UserInputError(f"{path}: not an Allan model (no 'axes'); expected the JSON of "
                             "`imuflow allan --json`")
    return d
