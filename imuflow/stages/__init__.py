"""Stages: each step of the dataflow as a plain object, built from typed params, with no
Zenoh and no Rerun (see :mod:`imuflow.stages.base` for the contract and
:mod:`imuflow.stages.harness` to run one in-process).

=====================  ==================================  ===========================
stage                  service                             module
=====================  ==================================  ===========================
:class:`Prefilter`     ``prefilter``                       :mod:`.prefilter`
:class:`Decimate`      ``decimate``                        :mod:`.decimate`
:class:`Denoise`       ``wavelet_denoise``                 :mod:`.denoise`
:class:`Spectrum`      ``spectrum``                        :mod:`.spectrum`
:class:`AllanMonitor`  ``allan_monitor``                   :mod:`.allan_monitor`
:class:`Fusion`        ``gnss_fusion``                     :mod:`.fusion`
:class:`NavEval`       ``nav_eval``                        :mod:`.nav_eval`
sources                ``source_sim``, ``source_mavlink``,  :mod:`.source_sim`, ...
                       ``source_mcap``, ``source_ulog``,     (:mod:`.source`: shared)
                       ``source_synth``
=====================  ==================================  ===========================
"""

import importlib

_HOME = {"AllanMonitor": "allan_monitor", "Denoise": "denoise", "Fusion": "fusion",
         "McapReplay": "source_mcap", "MavlinkSource": "source_mavlink", "NavEval": "nav_eval",
         "ParamError": "base", "Prefilter": "prefilter", "Report": "base", "SimSource": "source_sim",
         "Decimate": "decimate", "Spectrum": "spectrum", "SynthSource": "source_synth", "UlogSource": "source_ulog"}
__all__ = sorted(_HOME)


def __getattr__(name):
    # imported on first use: a node process pays only for its own stage's modules
    if name in _HOME:
        return getattr(importlib.import_module(f"imuflow.stages.{_HOME[name]}"), name)
    raise AttributeError(f"module 'imuflow.stages' has no attribute {name!r}")
