"""The plant: flaps, mixing chamber, tube, wall, cyclone and sensors, stepped every 5 s.

One call of :meth:`Plant.step` covers one sample ``[t_k, t_k + 5 s)``:

1. the actuators turn the commands ``a_c_cmd, a_f_cmd`` into positions
   (:mod:`mdfpyomo.plant.actuators`), held over the sample;
2. the mixing chamber gives the flows and ``T_in``
   (:mod:`mdfpyomo.plant.mixing`);
3. the tube is solved along l, quasi-steady, with the wall temperatures at
   ``t_k`` (:mod:`mdfpyomo.plant.tube`); its water and energy closure is
   recorded;
4. the wall advances 5 s under the heat the tube gave it
   (:mod:`mdfpyomo.plant.wall`);
5. the outlet moisture (plus the scenario's process noise ``dX``) enters the
   cyclone delay and lag (:mod:`mdfpyomo.plant.cyclone`);
6. the sensors read the result (:mod:`mdfpyomo.plant.sensors`).

It returns what is measured at ``t_k + 5 s``: ``T_in, T_out, F_in`` of the
sample just run (the flaps have not moved since), ``X_f`` at ``t_k + 5 s``,
and the positions and measured disturbances that held over the sample.  In
a log (:func:`simulate_log`), row ``k`` holds the commands, positions and
disturbances of the sample starting at ``t_k`` and the outputs measured at
``t_k``, i.e. before that sample's commands act; row 0's outputs are the
initial steady state.  The wall lags ``T_out`` of one sample by its 5 s
change (well under 0.01 K), the price of one tube solve per step.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from mdfpyomo.logs import LOG_COLUMNS, SAMPLE_TIME
from mdfpyomo.parameters import OperatingPoint, load_parameters
from mdfpyomo.plant import steady_memo
from mdfpyomo.plant.actuators import make_actuator
from mdfpyomo.plant.cyclone import Cyclone
from mdfpyomo.plant.disturbances import apply_scenario
from mdfpyomo.plant.mixing import MixResult, mix
from mdfpyomo.plant.parameters import PlantParameters, load_plant_parameters
from mdfpyomo.plant.sensors import Sensors
from mdfpyomo.plant.tube import Tube, TubeInlet, TubeResult
from mdfpyomo.plant.wall import Wall
from mdfpyomo.targets import RestTarget

#: Memo of :meth:`Plant.steady_state`: key -> (T_t, MixResult, TubeResult).
_STEADY: dict = {}
_STEADY_MAX = 4096

#: Disturbance names a step accepts (units: t/h, degC, kg/kg, degC, %, m, %).
DISTURBANCES = ("q_f", "T_amb", "W_amb", "T_hot", "X0", "d_f", "dX")


class Plant:
    """The independent MDF dryer plant.

    Parameters
    ----------
    params : plant parameters (default: ``data/parameters/plant.toml``).
    actuator : ``"perfect"``, ``"sticky"`` (model (1)) or ``"kano"``.
    noise : add measurement noise.
    seed : seed of the measurement noise.
    op : operating point giving the nominal disturbances (default: nominal.toml).

    Examples
    --------
    >>> plant = Plant(actuator="sticky")
    >>> y0 = plant.initialise(55.0, 35.0)
    >>> y1 = plant.step(55.2, 35.0, {"T_hot": 345.0})
    """

    def __init__(self, params: PlantParameters | None = None, actuator: str = "sticky",
                 noise: bool = False, seed: int = 0, op: OperatingPoint | None = None):
        self.params = params if params is not None else load_plant_parameters()
        self.op = op if op is not None else load_parameters().operating
        p = self.params
        self.dt = SAMPLE_TIME
        self.tube = Tube(p.tube, int(p.wall.n_seg), p.mixing.p_atm)
        self.wall = Wall(p.wall, p.tube.L, p.tube.D)
        self.cyclone = Cyclone(p.cyclone, self.dt)
        self.act_c = make_actuator(actuator, p.actuators)
        self.act_f = make_actuator(actuator, p.actuators)
        self.sensors = Sensors(p.sensors, noise, seed)
        self.time = 0.0
        self._true: dict[str, float] = {}
        self.max_water_error = 0.0
        self.max_energy_error = 0.0

    # -- pieces -----------------------------------------------------------
    def _disturbances(self, d: Mapping | None) -> dict[str, float]:
        op = self.op
        out = {"q_f": op.q_f, "T_amb": op.T_amb, "W_amb": op.W_amb, "T_hot": op.T_hot,
               "X0": op.X0, "d_f": self.params.tube.d_f, "dX": 0.0}
        for key, value in (d or {}).items():
            if key not in out:
                raise ValueError(f"unknown disturbance {key!r}; use {', '.join(DISTURBANCES)}")
            out[key] = float(value)
        if not 0.0 < out["X0"] < 100.0:
            raise ValueError(f"X0 must be inside 0..100 %, got {out['X0']:g}")
        return out

    def _inlet(self, a_c: float, a_f: float, d: dict) -> tuple[MixResult, TubeInlet]:
        m = mix(a_c, a_f, d["T_hot"], d["T_amb"], d["W_amb"], self.params.mixing, self.tube.A)
        q_d = d["q_f"] / 3.6 * (1.0 - d["X0"] / 100.0)  # t/h wet -> kg/s dry
        inlet = TubeInlet(F_da=m.F_da, r_in=m.r_in, T_in=m.T_in, q_d=q_d,
                          x_in=d["X0"] / (100.0 - d["X0"]), d_f=d["d_f"])
        return m, inlet

    def _record(self, a_c, a_f, d, m: MixResult, res: TubeResult, X_cyc: float) -> None:
        self.max_water_error = max(self.max_water_error, res.water_error)
        self.max_energy_error = max(self.max_energy_error, res.energy_error)
        self._true = {
            "time_s": self.time, "a_c_pos": a_c, "a_f_pos": a_f,
            "q_f": d["q_f"], "T_amb": d["T_amb"], "W_amb": d["W_amb"], "T_hot": d["T_hot"],
            "X0": d["X0"], "d_f": d["d_f"], "dX": d["dX"],
            "T_in": m.T_in, "T_mix": m.T_mix, "F_in": m.F_in, "F_hot": m.F_hot,
            "F_amb": m.F_amb, "W_in": m.W_in, "dp_fan": m.dp_fan, "P_fan": m.P_fan,
            "T_out": res.T_out, "W_out": res.W_out, "T_wb_out": res.T_wb_out,
            "T_p_out": res.T_p_out, "X": res.X_out, "X_cyclone_in": X_cyc,
            "E": res.E, "Q_wall": res.Q_wall, "Q_loss": self.wall.loss(d["T_amb"]),
            "T_t": float(np.mean(self.wall.T)), "T_t_min": float(np.min(self.wall.T)),
            "T_t_max": float(np.max(self.wall.T)),
            "X_f": self.cyclone.X_f,
            "water_error": res.water_error, "energy_error": res.energy_error,
        }

    def _measure(self) -> dict[str, float]:
        t = self._true
        out = {"a_c_pos": t["a_c_pos"], "a_f_pos": t["a_f_pos"]}
        out.update(self.sensors.measure(t))
        return out

    # -- public API -------------------------------------------------------
    def steady_state(self, a_c: float, a_f: float, disturbances: Mapping | None = None,
                     tol: float = 1e-4, max_iter: int = 60):
        """Steady state at flap *positions* ``a_c, a_f`` (%) without changing the plant.

        A fixed point of the wall temperatures (``tol`` in K), with the tube
        integrated at rtol 1e-9 inside the iteration: at the step's rtol the
        integrator's noise (~3e-3 K in the wall's heat) stalls the fixed
        point, at 1e-9 it settles below 1e-5 K.

        The result is a function of the plant's parameters, operating point,
        positions and disturbances, and of the tube's wet-bulb start guess
        (carried from solve to solve), and costs ~2.5 s; it is kept in a
        process-wide memo (:data:`_STEADY`) with the guess in its key and
        the guess it leaves restored on a hit, so that closed loops that
        start from the same resting point (a study's methods, the tests)
        compute it once and every later number is the same, to the bit.
        The memo is also kept on disk (:mod:`mdfpyomo.plant.steady_memo`),
        so that other processes (every ``mdfpyomo loop``, dask workers) read
        it back instead of computing it, to the same bits.

        Returns
        -------
        (wall temperatures, MixResult, TubeResult)
        """
        d = self._disturbances(disturbances)
        key = (self.params, self.op, float(a_c), float(a_f), tuple(sorted(d.items())), tol,
               max_iter, self.tube._guess_wb)
        if key not in _STEADY:
            if len(_STEADY) >= _STEADY_MAX:
                _STEADY.pop(next(iter(_STEADY)))
            entry = steady_memo.load(key, MixResult, TubeResult)
            if entry is None:
                entry = (self._steady_state(a_c, a_f, d, tol, max_iter), self.tube._guess_wb)
                steady_memo.save(key, *entry)
            _STEADY[key] = entry
        result, self.tube._guess_wb = _STEADY[key]
        return copy.deepcopy(result)

    def _steady_state(self, a_c: float, a_f: float, d: dict, tol: float, max_iter: int):
        """The fixed point of :meth:`steady_state` (no memo)."""
        m, inlet = self._inlet(a_c, a_f, d)
        tube, wall = self.tube, self.wall
        G = (self.params.tube.U_i * (m.F_da / self.params.tube.F_ref) ** 0.8 * math.pi
             * self.params.tube.D * self.params.tube.L / wall.n / 1000.0)  # kW/K per segment
        T_t = np.full(wall.n, 0.5 * (m.T_in + d["T_amb"]))
        rtol = min(self.params.tube.rtol, 1e-9)
        for _ in range(max_iter):
            res = tube.solve(inlet, T_t, rtol=rtol)
            # air temperature the segment effectively sees, then the wall
            # temperature at which gain from the air equals loss to ambient
            T_air = T_t + res.Q_seg / G
            T_new = (G * T_air + d["T_amb"] / wall.R) / (G + 1.0 / wall.R)
            done = np.max(np.abs(T_new - T_t)) < tol
            T_t = T_new
            if done:
                break
        res = tube.solve(inlet, T_t, rtol=rtol)
        return T_t, m, res

    def rest_flaps(self, target: RestTarget,
                   disturbances: Mapping | None = None) -> tuple[float, float]:
        """Flap positions ``(a_c, a_f)`` (%) at which the plant rests at ``target.X_f`` (%).

        Two flaps and one set point leave a curve of resting points; this
        picks the one the NMPC's regulariser picks (``NMPCConfig``): the
        minimum of ``w_T (T_in - T_in_ref)^2 + w_sum (a_c + a_f - sum_ref)^2``
        among the steady states of :meth:`steady_state` with the given X_f.
        A closed-loop test starts here, at rest at its first set point, and
        studies/step_feasibility walks the step test with it.

        Parameters
        ----------
        target : the set point X_f (%) and the regulariser (targets and
            weights) to rest by (``NMPCConfig.rest_target``).
        disturbances : disturbances held (default: the operating point's).

        Raises
        ------
        ValueError
            If no pair inside the travel limits gives ``X_f``.
        """
        X_f, T_in_ref, sum_ref = target.X_f, target.T_in_ref, target.sum_ref
        w_T, w_sum = target.w_T, target.w_sum
        d = self._disturbances(disturbances)
        act = self.params.actuators
        lo, hi = act.a_min + 0.5, act.a_max
        h = 0.05  # % of flap: finite-difference step

        def state(x):
            _, m, res = self.steady_state(x[0], x[1], d)
            return np.array([res.X_out + d["dX"], m.T_in])

        # Sequential quadratic programming: X_f and T_in linearised at x, the
        # regulariser minimised exactly on the linearised X_f = X_f line.
        x = np.clip(np.array([self.op.a_c, self.op.a_f], dtype=float), lo, hi)
        W = np.diag([w_T, w_sum])
        for _ in range(30):
            y = state(x)
            J = np.column_stack([(state(x + h * e) - y) / h for e in np.eye(2)])
            # cost rows: T_in - T_in_ref and a_c + a_f - sum_ref, linear in dx
            A = np.vstack([J[1], [1.0, 1.0]])
            r = np.array([y[1] - T_in_ref, x.sum() - sum_ref])
            K = np.block([[A.T @ W @ A, J[0][:, None]], [J[0][None, :], np.zeros((1, 1))]])
            rhs = np.concatenate([-A.T @ W @ r, [X_f - y[0]]])
            dx = np.linalg.solve(K, rhs)[:2]
            step = min(1.0, 3.0 / max(np.max(np.abs(dx)), 1e-12))  # at most 3 % a move
            x_new = np.clip(x + step * dx, lo, hi)
            # converged, or pinned at the travel limits (X_f out of reach)
            done = np.max(np.abs(x_new - x)) < 1e-4
            x = x_new
            if done:
                break
        miss = state(x)[0] - X_f
        if abs(miss) > 1e-3:
            raise ValueError(f"no flap pair gives X_f = {X_f:g} % at these disturbances "
                             f"(closest {X_f + miss:.2f} % at {x[0]:.1f}/{x[1]:.1f} %)")
        return float(x[0]), float(x[1])

    def initialise(self, a_c_cmd: float, a_f_cmd: float,
                   disturbances: Mapping | None = None) -> dict[str, float]:
        """Put the plant at rest at the steady state of these commands and disturbances.

        The actuators are put at rest at the commands; the wall, cyclone and
        delay line at the steady state.  Returns the measurements at t = 0.
        """
        a_c = self.act_c.reset(a_c_cmd)
        a_f = self.act_f.reset(a_f_cmd)
        d = self._disturbances(disturbances)
        T_t, m, res = self.steady_state(a_c, a_f, d)
        self.wall.T = T_t
        X = res.X_out + d["dX"]
        self.cyclone.reset(X)
        self.time = 0.0
        self.max_water_error = self.max_energy_error = 0.0
        self._record(a_c, a_f, d, m, res, X)
        return self._measure()

    def step(self, a_c_cmd: float, a_f_cmd: float,
             disturbances: Mapping | None = None) -> dict[str, float]:
        """Advance one 5 s sample.

        Parameters
        ----------
        a_c_cmd, a_f_cmd : flap commands for this sample, %.
        disturbances : values over this sample for some of
            :data:`DISTURBANCES` (``q_f`` t/h, ``T_amb`` degC, ``W_amb`` kg/kg,
            ``T_hot`` degC, ``X0`` %, ``d_f`` m, ``dX`` % process noise on X);
            the others are nominal.

        Returns
        -------
        Measurements at the end of the sample, with the log's names
        (``a_c_pos, a_f_pos, q_f, T_amb, W_amb, T_hot, T_in, T_out, F_in,
        X_f``); see the module docstring for their timing.
        """
        if not self._true:
            raise RuntimeError("call Plant.initialise before Plant.step")
        a_c = self.act_c(a_c_cmd)
        a_f = self.act_f(a_f_cmd)
        d = self._disturbances(disturbances)
        m, inlet = self._inlet(a_c, a_f, d)
        res = self.tube.solve(inlet, self.wall.T)
        self.wall.advance(res.Q_seg, d["T_amb"], self.dt)
        X = res.X_out + d["dX"]
        self.cyclone.advance(X)
        self.time += self.dt
        self._record(a_c, a_f, d, m, res, X)
        return self._measure()

    def true_values(self) -> dict[str, float]:
        """True internal values of the last sample (no noise).

        Keys include ``X`` (moisture leaving the tube, %), ``X_cyclone_in``
        (with process noise), ``X_f`` (true, at the sample's end), ``X0``,
        ``d_f``, ``T_t`` (mean wall temperature) and its min/max, the actual
        flap positions, ``T_in``, ``T_out``, ``F_in``, ``F_hot``, ``F_amb``,
        ``E`` (evaporation, kg/s), ``W_out``, ``T_wb_out``, ``Q_wall`` (kW),
        and the tube's ``water_error`` and ``energy_error``.
        """
        return dict(self._true)


def _row_disturbances(row) -> dict[str, float]:
    return {k: float(row[k]) for k in DISTURBANCES if k in row}


def simulate_log(inputs: pd.DataFrame, plant_params: PlantParameters | None = None,
                 actuator: str = "sticky", noise: bool = False, seed: int = 0,
                 scenario: str | None = None, op: OperatingPoint | None = None) -> pd.DataFrame:
    """Simulate the plant over an inputs table; return a log-schema DataFrame.

    Parameters
    ----------
    inputs : inputs table (:data:`mdfpyomo.excitation.INPUTS_COLUMNS`; an
        optional ``d_f`` column, m, and ``dX``, %).
    plant_params : plant parameters (default: plant.toml).
    actuator : ``"perfect"``, ``"sticky"`` or ``"kano"``.
    noise : measurement noise on the measured signals.
    seed : seed of the measurement noise and of the noise scenario.
    scenario : ``None``, ``"steps"`` or ``"noise"``: its deviations are added
        to the table's disturbances (:func:`mdfpyomo.plant.disturbances.apply_scenario`).
    op : operating point (default: nominal.toml).

    Returns
    -------
    DataFrame with the columns of :data:`mdfpyomo.logs.LOG_COLUMNS`, then
    ``X0_true`` (%), ``d_f`` (m), ``X_true`` (moisture leaving the tube, %),
    ``X_f_true`` (noise-free X_f, %), ``T_t_mean`` (degC), and ``X_fR`` with
    a scenario.  The plant starts at the steady state of the first row.
    """
    p = plant_params if plant_params is not None else load_plant_parameters()
    op = op if op is not None else load_parameters().operating
    if scenario is not None:
        inputs = apply_scenario(inputs, scenario, p, op, seed)
    inputs = inputs.reset_index(drop=True)
    plant = Plant(p, actuator=actuator, noise=noise, seed=seed, op=op)
    records = inputs.to_dict("records")
    first = records[0]
    y = plant.initialise(first["a_c_cmd"], first["a_f_cmd"], _row_disturbances(first))
    truth = plant.true_values()
    cols = {c: [] for c in LOG_COLUMNS}
    extra = {c: [] for c in ("X0_true", "d_f", "X_true", "X_f_true", "T_t_mean")}
    for row in records:
        # outputs measured at t_k, before this row's commands act
        for c in ("T_in", "T_out", "F_in", "X_f"):
            cols[c].append(y[c])
        extra["X_true"].append(truth["X"])
        extra["X_f_true"].append(truth["X_f"])
        extra["T_t_mean"].append(truth["T_t"])
        y = plant.step(row["a_c_cmd"], row["a_f_cmd"], _row_disturbances(row))
        truth = plant.true_values()
        cols["time_s"].append(float(row["time_s"]))
        cols["a_c_cmd"].append(float(row["a_c_cmd"]))
        cols["a_f_cmd"].append(float(row["a_f_cmd"]))
        for c in ("a_c_pos", "a_f_pos", "q_f", "T_amb", "W_amb", "T_hot"):
            cols[c].append(y[c])
        extra["X0_true"].append(truth["X0"])
        extra["d_f"].append(truth["d_f"])
    out = pd.DataFrame({**cols, **extra})
    if scenario is not None:
        out["X_fR"] = inputs["X_fR"].to_numpy()
    out.attrs["max_water_error"] = plant.max_water_error
    out.attrs["max_energy_error"] = plant.max_energy_error
    return out
