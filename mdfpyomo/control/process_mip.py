"""Problem (17) with model (1) as disjunctions on any process model, solved as a MIP.

The same problem as :class:`mdfpyomo.control.process_nmpc.ProcessNMPC`
with the :class:`~mdfpyomo.control.links.StickSlip` link: the positions of
the sticky inputs are those of model (1) (:func:`mdfpyomo.stiction.mip.build_stick_slip`:
per move a stuck / up / down disjunction, u_a(-1) the position now, the
tail tied to the steady state), big-M by :func:`mdfpyomo.stiction.mip.transform`.
On a linear process (the identified loops) this is a mixed-integer QP;
on a nonlinear one (a user's model) a MINLP.  SCIP solves it every
execution (``scip_direct``, :class:`mdfpyomo.control.scip.Scip`) within
the time limit, from the previous plan as a start; the held numbers are
fixed Vars set before each solve (SCIP's model is rebuilt each time).
Without an incumbent in time the previous plan's next move is sent, as
for the NLP.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import pyomo.environ as pyo
from pyomo.common.collections import ComponentMap

from mdfpyomo.control.links import StickSlip
from mdfpyomo.control.process_nmpc import ProcessNMPC, ProcessNMPCConfig, ProcessNMPCResult
from mdfpyomo.kept_nlp import SolveStats
from mdfpyomo.process.interface import ProcessModel
from mdfpyomo.process.steady_state import POINT
from mdfpyomo.stiction.mip import StickSlipConfig, transform


@dataclass(frozen=True)
class ProcessMIPConfig:
    """Options of the MIP.

    Attributes
    ----------
    time_limit : SCIP's limit per execution, s.
    rel_gap : relative gap at which SCIP stops.
    """

    time_limit: float = 4.0
    rel_gap: float = 1e-4


class ProcessMIPNMPC(ProcessNMPC):
    """Problem (17) with model (1) in it (module docstring).

    Parameters
    ----------
    model : the process.
    cfg : horizons and options.
    mip : SCIP's limits.
    """

    def __init__(self, model: ProcessModel, cfg: ProcessNMPCConfig = ProcessNMPCConfig(),
                 mip: ProcessMIPConfig = ProcessMIPConfig()):
        self.mip = mip
        r = model.input(model.sticky_inputs[0]) if model.sticky_inputs else model.inputs[0]
        self._band = StickSlipConfig(f_s=model.f_s, lo=r.lb, hi=r.ub)
        super().__init__(model, cfg, link=StickSlip(lo=r.lb, hi=r.ub))

    def _compile(self) -> None:
        from mdfpyomo.control.scip import Scip

        transform(self.m, self.m.stick, self._band)
        self._held_vars = self._held()
        self._opt = Scip()

    def initialise(self, positions: dict, disturbances: dict, parameters: dict) -> None:
        # the horizon at rest, as for the NLP; the model's own Vars carry the start
        from mdfpyomo.process.steady_state import solve_steady

        ss = solve_steady(self.model, inputs=positions, disturbances=disturbances,
                          parameters=parameters)
        m = self.m
        for name, v in ss.items():
            for blk, pts in ((m.proc, list(m.time)), (m.ss, [POINT])):
                comp = blk.component(name)
                if comp is not None and comp.ctype is pyo.Var:
                    for t in pts:
                        if not comp[t].fixed:
                            comp[t].set_value(v)
        for i in self.names:
            for k in m.moves:
                m.u[i, k].set_value(positions[i])
        st = m.stick
        for (i, k) in st.u_a:
            st.u_a[i, k].set_value(positions.get(i, 0.0))
        self._initialised = True

    def solve(self, state: dict, history: dict, u_prev: dict, disturbances: dict,
              parameters: dict, setpoints: dict) -> ProcessNMPCResult:
        from mdfpyomo.control.mip_config import solve_mip

        t_start = time.perf_counter()
        positions = {i: float(history[i][0]) for i in self.names}
        if not self._initialised:
            self.initialise(positions, disturbances, parameters)
        m, p, t0 = self.m, self.m.proc, self.m.time.first()
        values = ComponentMap()
        for s in self.states:
            values[p.component(s)[t0]] = state[s]
        for i in self.names:
            values[p.component(i)[t0]] = history[i][self.model.input(i).delay]
            values[m.u_prev[i]] = u_prev[i]
            values[m.u_now[i]] = positions[i]
            for j in range(1, self.model.input(i).delay + 1):
                values[m.u_past[i, j]] = history[i][j - 1]
        for c in self.model.controlled:
            values[m.r[c.name]] = setpoints[c.name]
        for d in self.model.disturbances:
            values[p.component(d.name)[t0]] = disturbances[d.name]
        for q in self.model.parameters:
            values[p.component(q.name)] = parameters[q.name]
        for v, val in values.items():
            v.fix(float(val))
        status, incumbent, bound, found = solve_mip(
            self._opt, m, self.mip.time_limit, {"display/verblevel": 0}, True,
            rel_gap=self.mip.rel_gap)
        wall = time.perf_counter() - t_start
        stats = SolveStats(success=found, status=0 if found else -1, message=status,
                           iterations=0, wall_s=wall, ipopt_s=wall,
                           objective=incumbent if found else math.nan)
        return self._result(stats, u_prev, dict)
