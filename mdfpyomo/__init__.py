"""mdfpyomo: stiction-aware nonlinear MPC of an MDF fibre dryer (Pyomo, Pyomo.DAE).

The public Python API (docs/api.md), importable from the package itself::

    from mdfpyomo import build_dryer, NMPC, MPCWindup, run_loop, LoopConfig

- model blocks: :func:`build_dryer`, :func:`build_steady_state`,
  :func:`solve_steady_state`, :class:`DryerConfig`;
- parameters: :func:`load_parameters`, :func:`with_overrides`, :class:`Parameters`;
- flap links: :class:`FlapLink`, :class:`Direct`, :class:`MPCWindup`,
  :class:`DeadbandPenalty`, :class:`StickSlip`, :class:`Tanh`;
- controllers and estimator: :class:`NMPC`, :class:`NMPCConfig`,
  :class:`MIPNMPC`, :class:`MIQPNMPC`, :class:`MIPConfig`, :class:`MHE`,
  :class:`MHEConfig`;
- closed loops and studies: :func:`run_loop`, :class:`LoopConfig`,
  :data:`METHODS`, :class:`Method`, :func:`run_table`,
  :func:`load_compensation`;
- fitting: :func:`fit_log`, :class:`FitConfig`, :func:`read_log`;
- any process (docs/own-process.md): :class:`ProcessModel`, :class:`ManipulatedInput`,
  :class:`ControlledOutput`, :class:`MeasuredOutput`, :class:`Disturbance`,
  :class:`Parameter`, :class:`ProcessNMPC`, :class:`ProcessNMPCConfig`,
  :class:`ProcessMHE`, :class:`ProcessMHEConfig`, :class:`SimulatedPlant`,
  :func:`run_model_loop`, :class:`ModelLoopConfig`, :class:`LoopModel`,
  :func:`read_loop_model`, :func:`run_identified_loop`.

The names are loaded on first use (PEP 562), so ``import mdfpyomo`` and the
command line stay fast.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> the module that defines it
_API = {
    "build_dryer": "mdfpyomo.model.dryer",
    "DryerConfig": "mdfpyomo.model.dryer",
    "build_steady_state": "mdfpyomo.model.steady_state",
    "solve_steady_state": "mdfpyomo.model.steady_state",
    "load_parameters": "mdfpyomo.parameters",
    "with_overrides": "mdfpyomo.parameters",
    "Parameters": "mdfpyomo.parameters",
    "FlapLink": "mdfpyomo.control.links",
    "Direct": "mdfpyomo.control.links",
    "MPCWindup": "mdfpyomo.control.links",
    "DeadbandPenalty": "mdfpyomo.control.links",
    "StickSlip": "mdfpyomo.control.links",
    "Tanh": "mdfpyomo.control.links",
    "NMPC": "mdfpyomo.control.nmpc",
    "NMPCConfig": "mdfpyomo.control.nmpc",
    "MIPNMPC": "mdfpyomo.control.mip_nmpc",
    "MIPConfig": "mdfpyomo.control.mip_nmpc",
    "MIQPNMPC": "mdfpyomo.control.miqp_nmpc",
    "MHE": "mdfpyomo.estimation.mhe",
    "MHEConfig": "mdfpyomo.estimation.mhe",
    "run_loop": "mdfpyomo.loop.runner",
    "LoopConfig": "mdfpyomo.loop.runner",
    "METHODS": "mdfpyomo.loop.methods",
    "Method": "mdfpyomo.loop.methods",
    "run_table": "mdfpyomo.loop.tables",
    "load_compensation": "mdfpyomo.stiction.settings",
    "fit_log": "mdfpyomo.estimation.fit",
    "FitConfig": "mdfpyomo.estimation.fit",
    "read_log": "mdfpyomo.logs",
    "ProcessModel": "mdfpyomo.process.interface",
    "ManipulatedInput": "mdfpyomo.process.interface",
    "ControlledOutput": "mdfpyomo.process.interface",
    "MeasuredOutput": "mdfpyomo.process.interface",
    "Disturbance": "mdfpyomo.process.interface",
    "Parameter": "mdfpyomo.process.interface",
    "ProcessNMPC": "mdfpyomo.control.process_nmpc",
    "ProcessNMPCConfig": "mdfpyomo.control.process_nmpc",
    "ProcessMHE": "mdfpyomo.estimation.process_mhe",
    "ProcessMHEConfig": "mdfpyomo.estimation.process_mhe",
    "SimulatedPlant": "mdfpyomo.process.plant",
    "run_model_loop": "mdfpyomo.loop.process_loop",
    "ModelLoopConfig": "mdfpyomo.loop.process_loop",
    "LoopModel": "mdfpyomo.process.loop_model",
    "read_loop_model": "mdfpyomo.process.loop_model",
    "run_identified_loop": "mdfpyomo.loop.identified_loop",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mdfpyomo' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
