"""Allan variance analysis of MEMS IMU signals (Ma, Zheng & Wu 2007, section 3; IEEE Std
952-1997 Annex C; NIST SP 1065).

Modules:

- :mod:`~imuflow.allan.deviation`: ADEV (overlapping, non-overlapping, strided), MDEV, TDEV,
  HDEV, OHDEV, TOTDEV on rates, increments or angles; tau grids; vectorised over axes.
- :mod:`~imuflow.allan.family`: every one of them at chosen cluster times with EDF and bounds.
- :mod:`~imuflow.allan.confidence`: Greenhall EDF, chi-square intervals, noise type per tau.
- :mod:`~imuflow.allan.model`: the five-term IEEE 952 model sigma^2(tau) of Q, N, B, K, R.
- :mod:`~imuflow.allan.identify`: Q, N, B, K, R by weighted NNLS and by the slope method, on
  every axis of a deviation (:func:`finish_result`).
- :mod:`~imuflow.allan.streaming`: bounded-memory octave estimator, static detector, monitor.
- :mod:`~imuflow.allan.offline`: whole-record analysis from chunks or arrays.
- :mod:`~imuflow.allan.guards`: checks that explain what would make a result wrong.
- :mod:`~imuflow.allan.report`: tables, Kalibr yaml, EKF parameters, PNG, the paper's tables.
- :mod:`~imuflow.allan.result`: the result dataclasses.
- :mod:`~imuflow.allan.synth`: noise with known terms for benchmarks.
"""

from imuflow.allan.confidence import ONE_SIGMA, chi2_interval, edf_greenhall
# the generic ``deviation.deviation(kind, ...)`` is not re-exported: its name would hide the
# submodule ``imuflow.allan.deviation``
from imuflow.allan.deviation import (Deviation, adev, hdev, mdev, oadev, ohdev, tau_grid,
                                     tdev, to_phase, totdev)
from imuflow.allan.identify import finish_result, fit_nnls, fit_slope
from imuflow.allan.model import model_adev
from imuflow.allan.offline import analyse_arrays, analyse_stream
from imuflow.allan.report import (ekf_params, kalibr_yaml, paper_tables, plot, report_dict,
                                  table)
from imuflow.allan.result import AllanResult, AxisResult, NoiseTerm
from imuflow.allan.streaming import AllanMonitor, StaticDetector, StreamingAllan

__all__ = [
    "ONE_SIGMA", "chi2_interval", "edf_greenhall", "Deviation", "adev", "hdev",
    "mdev", "oadev", "ohdev", "tau_grid", "tdev", "to_phase", "totdev", "fit_nnls", "fit_slope",
    "model_adev", "analyse_arrays", "analyse_stream", "finish_result", "ekf_params",
    "kalibr_yaml", "paper_tables", "plot", "report_dict", "table", "AllanResult",
    "AxisResult", "NoiseTerm", "AllanMonitor", "StaticDetector", "StreamingAllan",
]
