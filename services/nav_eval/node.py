"""Navigation evaluation service: the evaluation stage (imuflow/stages/nav_eval.py) on the
fused rows, the truth and the reference (each NavState's ``kind`` says which it is); writes the
summary to the run folder."""

import json
from pathlib import Path

from imuflow.ins.rows import NavRows
from imuflow.jsontext import clean
from imuflow.msg import nav as nav_msg
from imuflow.stages.nav_eval import NavEval as Stage

from .views import NavEvalViews


def decode(name, msg):
    sol = nav_msg.solution_from_arrays(msg.arrays, nav_msg.datum_of(msg))
    if name != "nav":
        return sol
    n = len(sol)
    return NavRows(sol, nav_msg.std_from_arrays(msg.arrays, n), nav_msg.flags_from_arrays(msg.arrays, n))


class NavEval:
    def __init__(self, node):
        self.node = node
        self.stage = Stage.from_params(node.params, report=node)
        self.views = NavEvalViews(node)

    def on_message(self, name, msg):
        if not len(msg):
            return
        value = decode(name, msg)
        kind = msg.fields.kind if name != "nav" else None
        if name != "nav":
            self.views.track(value, kind if kind in ("truth", "reference") else name)
        else:
            self.views.track(value.solution, "estimate")
        self.views.draw(self.stage.process(value, name, kind))

    def on_end(self):
        summary = self.stage.finish()
        if summary is None:
            return
        path = Path(self.node.config.run_dir) / self.node.params["report"]
        # strict JSON: what is not compared (NaN) is null, beside the reason given
        path.write_text(json.dumps(clean(summary), indent=1, allow_nan=False))
        self.views.finish()
