"""The paper's A/B experiment (Ma, Zheng & Wu 2007, section 5 and Fig. 7), run in-process.

- :mod:`imuflow.experiment.environments`: the paper's flight and the IMU environments
  (vibration rules);
- :mod:`imuflow.experiment.chains`: the A/B graph's nodes run in-process with the services'
  own stages and params, each chain a wiring of them;
- :mod:`imuflow.experiment.runner`: one simulated flight through each variant (IMU
  environment x chain), many seeds in parallel;
- :mod:`imuflow.experiment.free_inertial`: free-inertial references and their closed forms;
- :mod:`imuflow.experiment.diagnostics`: the fusion's state at the outage, the heading and
  receiver checks;
- :mod:`imuflow.experiment.stats`: statistics over seeds (and the paper's own figures);
- :mod:`imuflow.experiment.tables`: the Markdown tables of the results;
- :mod:`imuflow.experiment.figures`: the Fig. 7 analogue, the variants' figure, the Rerun
  recording;
- :mod:`imuflow.experiment.paper_results`: the paper's other figures (Fig. 3, 4, 6; Tables 3
  and 4) and the noise table;
- :mod:`imuflow.experiment.bias_models`: what the bias models predict over the outage;
- :mod:`imuflow.experiment.findings`: the report's conclusions, each computed from the results;
- :mod:`imuflow.experiment.report`: the Markdown report, EXPERIMENT.md.

``imuflow experiment paper`` (:mod:`imuflow.cli.experiment`) runs both.
"""

from imuflow.experiment.chains import CHAINS
from imuflow.experiment.environments import ENVIRONMENTS
from imuflow.experiment.runner import (DEFAULT_VARIANTS, HEADLINE, Variant, parse_variants,
                                       run_experiment, run_seed)

__all__ = ["CHAINS", "DEFAULT_VARIANTS", "ENVIRONMENTS", "HEADLINE", "Variant",
           "parse_variants", "run_experiment", "run_seed"]
