"""The paper's A/B experiment (Ma, Zheng & Wu 2007, section 5 and Fig. 7), run in-process.

- :mod:`imuflow.experiment.runner`: one simulated flight through a named variant (IMU
  environment x processing chain) with the library code the services use; many seeds in
  parallel; the free-inertial references and their closed forms.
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

from imuflow.experiment.runner import (CHAINS, DEFAULT_VARIANTS, ENVIRONMENTS, HEADLINE,
                                       Variant, parse_variants, run_experiment, run_seed)

__all__ = ["CHAINS", "DEFAULT_VARIANTS", "ENVIRONMENTS", "HEADLINE", "Variant",
           "parse_variants", "run_experiment", "run_seed"]
