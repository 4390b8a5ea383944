"""The one table of closed-loop methods: name -> actuator, flap link, controller, settings.

The runner (:func:`mdfpyomo.loop.runner.run_loop`), the command line
(``mdfpyomo loop --method``, its choices and help) and the study tables all
read :data:`METHODS`.  A method is a row:

- ``actuator``: the plant's flaps, ``perfect`` or ``sticky`` (model (1)
  with the plant's own f_s, data/parameters/plant.toml);
- ``link``: a function of the run's :class:`~mdfpyomo.loop.runner.LoopConfig`
  that returns the :class:`~mdfpyomo.control.links.FlapLink` the NMPC
  carries (it reads its settings from the config: K, mu, ...);
- ``controller``: a function ``(params, cfg, link) -> NMPC`` (default
  :func:`nlp_controller`, problem (17) on the kept NLP);
- ``external_windup``: the compensator (18) sits between the NMPC's command
  and the flap (``ext-windup``);
- ``settings``: the names of the settings that apply (for the help).

Adding a method is one link class (if the existing ones do not serve) and
one row here (docs/design.md, "Adding a method").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

# The links and controllers are imported when a row is used, not here: the
# command line reads this table for its --method choices before it loads Pyomo.


def nlp_controller(params, cfg, link):
    """Problem (17) on the kept NLP, solved by cyipopt, with ``link``."""
    from mdfpyomo.control.nmpc import NMPC

    return NMPC(params, cfg.nmpc, link=link)


def mip_controller(params, cfg, link):
    """The MINLP (SCIP, MindtPy or the pattern NLP) or the linearised MIQP (Gurobi, SCIP)."""
    if cfg.mip.formulation == "miqp":
        from mdfpyomo.control.miqp_nmpc import MIQPNMPC

        return MIQPNMPC(params, cfg.nmpc, mip=cfg.mip.miqp())
    from mdfpyomo.control.mip_nmpc import MIPNMPC

    return MIPNMPC(params, cfg.nmpc, mip=cfg.mip.minlp(), link=link)


def _direct(cfg):
    from mdfpyomo.control.links import Direct

    return Direct()


def _mpc_windup(cfg):
    from mdfpyomo.control.links import MPCWindup

    return MPCWindup(cfg.compensation.windup)


def _deadband(cfg):
    from mdfpyomo.control.links import DeadbandPenalty

    return DeadbandPenalty(cfg.compensation.deadband)


def _stick_slip(cfg):
    from mdfpyomo.control.links import StickSlip

    return StickSlip(transformation=cfg.mip.transformation)


def _tanh(cfg):
    from mdfpyomo.control.links import Tanh

    return Tanh(tau=cfg.tanh_tau)


@dataclass(frozen=True)
class Method:
    """One row of the method table (module docstring)."""

    actuator: str
    link: Callable
    help: str
    controller: Callable = nlp_controller
    external_windup: bool = False
    settings: tuple = ()


METHODS: dict[str, Method] = {
    "perfect": Method("perfect", _direct, "perfect flaps, problem (17)"),
    "nocomp": Method("sticky", _direct, "sticky flaps, the NMPC unaware (no compensation)"),
    "ext-windup": Method("sticky", _direct,
                         "sticky flaps, the windup compensator (18) between the NMPC and "
                         "the flaps, the NMPC unaware", external_windup=True,
                         settings=("K", "reset_tol")),
    "mpc-windup": Method("sticky", _mpc_windup,
                         "sticky flaps, the MPC-aware windup (19)-(21)",
                         settings=("K", "tau")),
    "db-penalty": Method("sticky", _deadband,
                         "sticky flaps, the deadband penalty (22)-(24) in the NMPC's cost",
                         settings=("mu", "tau1", "tau2", "eps", "origin")),
    "mip": Method("sticky", _stick_slip,
                  "sticky flaps, model (1) in the NMPC as disjunctions: a MINLP, or the "
                  "linearised MIQP (--solver, docs/mip.md)", controller=mip_controller),
    "tanh-model": Method("sticky", _tanh,
                         "sticky flaps, the smoothed model (2)-(3) as constraints (the "
                         "paper's reference [8]; --tanh-tau)"),
}


#: Baselines that run only on a process model (``loop --model``): the loop's own PI,
#: and Hägglund's knocker on it (:mod:`mdfpyomo.control.pi`).
BASELINE_METHODS = ("pi", "pi-knocker")
BASELINE_HELP = {"pi": "the loop's own PI (read from its log, else SIMC from the model); "
                       "--model only",
                 "pi-knocker": "that PI with Hägglund's knocker (pulses of f_s every 3 "
                               "samples); --model only"}


def method(name: str) -> Method:
    """The row of ``name``; a ValueError naming the known methods otherwise."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; use {', '.join(METHODS)}")
    return METHODS[name]
