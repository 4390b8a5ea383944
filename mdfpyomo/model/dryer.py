"""The grey-box MDF dryer, paper eqs. (4)-(16), as a Pyomo block.

``build_dryer(b, time, params, cfg)`` adds the equations below to block
``b`` for every point of ``time``.  If ``time`` is a pyomo.dae
``ContinuousSet`` the block is dynamic (``dT_t_dt``, ``dX_f_dt`` are
DerivativeVars); otherwise it is a steady state, the same right-hand sides
set to zero.  Each right-hand side is written once, in a rule function that
both uses share.

Conventions: temperatures in degC (Pyomo has no offset units; temperature
Vars carry ``delta_degC``, i.e. the difference to 0 degC, which is what the
paper's enthalpy (6) and Stull's formula take); flaps, fibre moistures X0,
X, X_f in % (wet basis); ``q_f`` in t/h; flows in kg/s; ``W_amb``,
``W_out`` specific humidities in kg/kg.  With ``x = X/100`` and
``q = q_f`` in kg/s:

Mixing chamber: explicit, Pyomo Expressions (no NLP variables)

- ``F_in`` (13):             F_in = K_f (1 - exp(-7.1 (a_c + a_f)/100))
- ``phi_hot`` (14) with (4): F_hot / F_in = K_T sqrt(a_c) / (sqrt(a_f) + K_T sqrt(a_c)),
                             i.e. F_hot sqrt(a_f) = K_T F_amb sqrt(a_c) and F_in = F_amb + F_hot;
                             ``F_hot`` = phi_hot F_in, ``F_amb`` = F_in - F_hot
- ``H_in``, ``T_in`` (5):    H_in = H(T_in, W) = (1 - phi_hot) H(T_amb, W) + phi_hot H(T_hot, W)
                             (F_in cancels), T_in from the inverse of (6)
                             (``properties.temperature``)

Drying tube (wet basis, docs/design.md section 1)

- ``F_out`` (7), Expression: F_out = F_in + E
- ``tube_water_eqn`` (7):    q x0 = E + (q - E) x
- ``humidity_out_eqn``:      F_out W_out = F_in W + E
- ``tube_energy_eqn`` (8):   F_in H(T_in, W) + q ((1-x0) C_pf + x0 C_pw) T_fin
                             = Q_T + F_out H(T_out, W_out)
                               + q (1-x0) C_pf T_out + (q - E) x C_pw T_out
  (the fibre leaves at the outlet air temperature T_out)
- ``Q_T`` (9):               Q_T = dT_M A U,  dT_M = (T_in + T_out)/2 - T_t
- ``wall_ode_eqn`` (10):     (m_t C_pt + m_w C_pl) dT_t/dt = Q_T - Q_ins
- ``Q_ins``, ``T_w`` (11), Expressions: Q_ins = (T_t - T_w) A_e k/(e_w + e_t)
                             = (T_w - T_amb) A_e U_e, solved:
                             Q_ins = A_e (T_t - T_amb) / ((e_w + e_t)/k + 1/U_e),
                             T_w = T_amb + Q_ins / (A_e U_e)
- ``humidity_law_eqn`` (15)-(16):
                             x = gamma1 - gamma2 (T_out - T_wb)/dT_scale,
                             gamma2 = 0.9 gamma1 + 0.13
- ``wet_bulb_eqn``:          T_wb = Stull(T_out, RH(T_out, W_out)), or the
                             exact psychrometric balance (``cfg.wet_bulb``)

Cyclone and delay

- ``X_delayed``, Expression: X(t - t_d), or the history ``X_hist(t)`` while
                             t - t_d lies before the horizon; in steady
                             state X_delayed = X
- ``cyclone_ode_eqn`` (12):  tau dX_f/dt = X_delayed + X_bias - X_f
  with ``X_bias`` a moisture bias entering the cyclone, fixed at 0: the
  paper's model.  It is the integrating disturbance of the offset-free
  loop (docs/closed-loop.md): the MHE may estimate it as a random walk
  and the NMPC holds it over its horizon; T_out does not see it.

Why Expressions: every quantity with an explicit solution is substituted
rather than solved for, so that the NLP holds only the tube's implicit
variables (E, X, W_out, T_out, T_wb) and the states (docs/speed.md: with
the derivatives substituted by ``discretize`` and the NMPC's flap
positions by the NMPC, its NLP shrinks from 2 340 to 1 006 free variables).  Read them
with ``pyo.value(b.T_in[t])``; :func:`steady_values` includes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import pyomo.environ as pyo
from pyomo.dae import ContinuousSet, DerivativeVar
from pyomo.environ import units as u

from mdfpyomo import properties
from mdfpyomo.parameters import DryerParameters

DEG = u.delta_degC
PCT = u.percent


@dataclass(frozen=True)
class DryerConfig:
    """Options of the dryer block.

    Attributes
    ----------
    wet_bulb : ``"stull"`` (the paper's reference [25]) or
        ``"psychrometric"`` (exact adiabatic-saturation balance).
    """

    wet_bulb: str = "stull"

    def __post_init__(self):
        if self.wet_bulb not in ("stull", "psychrometric"):
            raise ValueError(f"wet_bulb must be 'stull' or 'psychrometric', not {self.wet_bulb!r}")


#: Names of the time-indexed inputs and disturbances (fixed Vars).
INPUTS = ("a_c", "a_f")
DISTURBANCES = ("q_f", "T_amb", "W_amb", "T_hot", "X0")
#: Disturbances no sensor measures, that an estimator may estimate (fixed at 0 otherwise).
ESTIMATED_DISTURBANCES = ("X_bias",)
#: Differential states.
STATES = ("T_t", "X_f")
#: Measured outputs.
OUTPUTS = ("X_f", "T_in", "F_in", "T_out")
#: Scalar parameter Vars that estimation may unfix.
PARAMETER_VARS = ("K_f", "K_T", "gamma1", "tau", "U", "T_fin")

#: Explicit quantities: time-indexed Expressions, read like the variables.
EXPLICIT = ("F_in", "F_hot", "F_amb", "T_in", "F_out", "Q_ins", "T_w", "X_delayed")

# Typical values: initial guesses before the steady state is solved.
_GUESS = {"E": 2.5, "X": 10.0, "W_out": 0.05, "T_out": 75.0, "T_wb": 46.0,
          "T_t": 130.0, "X_f": 10.0}


def _H(T, W):
    """Enthalpy (6) of a temperature Var (delta_degC) and humidity, kJ/kg."""
    return properties.enthalpy(T / DEG, W) * u.kJ / u.kg


def build_dryer(b, time, params: DryerParameters, cfg: DryerConfig = DryerConfig()):
    """Add the dryer equations (4)-(16) to block ``b`` over ``time``.

    Parameters
    ----------
    b : Pyomo Block (or model) to build into.
    time : ContinuousSet for a dynamic block, any other Set (one point) for a
        steady state.  Not created here: the caller owns the time set.
    params : model constants; K_f, K_T, gamma1, tau and U become fixed Vars.
    cfg : block options.

    Returns
    -------
    The block ``b``.
    """
    dynamic = isinstance(time, ContinuousSet)
    p = params
    b.dynamic = dynamic

    # --- estimable parameters: Vars fixed by default -----------------------
    b.K_f = pyo.Var(initialize=p.K_f, bounds=(1.0, 500.0), units=u.kg / u.s,
                    doc="saturation air flow of (13)")
    b.K_T = pyo.Var(initialize=p.K_T, bounds=(0.01, 100.0), units=u.dimensionless,
                    doc="flow-ratio coefficient of (14)")
    b.gamma1 = pyo.Var(initialize=p.gamma1, bounds=(0.0, 2.0), units=u.dimensionless,
                       doc="humidity-law coefficient of (15)")
    b.tau = pyo.Var(initialize=p.tau, bounds=(1.0, 1000.0), units=u.s,
                    doc="cyclone time constant of (12)")
    b.U = pyo.Var(initialize=p.U, bounds=(0.1, 1000.0), units=u.W / u.m**2 / u.K,
                  doc="air-to-tube convection coefficient of (9)")
    # a Var so that a fit told the inlet moisture X0 can calibrate the energy
    # balance (8) with it: X0 and any heat term act alike on T_out, so a fit
    # that estimates X0 cannot estimate T_fin (docs/estimation.md)
    b.T_fin = pyo.Var(initialize=p.T_fin, bounds=(0.0, 150.0), units=DEG,
                      doc="fibre inlet temperature of (8), degC")
    for name in PARAMETER_VARS:
        getattr(b, name).fix()

    # --- fixed constants ----------------------------------------------------
    b.A = pyo.Param(initialize=p.A, units=u.m**2, doc="inner tube surface")
    b.A_e = pyo.Param(initialize=p.A_e, units=u.m**2, doc="outer insulation surface")
    b.C_wall = pyo.Param(initialize=p.m_t * p.C_pt + p.m_w * p.C_pl, units=u.kJ / u.K,
                         doc="heat capacity of tube and covering, m_t C_pt + m_w C_pl")
    b.k = pyo.Param(initialize=p.k, units=u.W / u.m / u.K, doc="wall conductivity")
    b.e_wall = pyo.Param(initialize=p.e_w + p.e_t, units=u.m, doc="e_w + e_t")
    b.U_e = pyo.Param(initialize=p.U_e, units=u.W / u.m**2 / u.K, doc="outer convection")
    b.C_pw = pyo.Param(initialize=p.C_pw, units=u.kJ / u.kg / u.K, doc="water specific heat")
    b.C_pf = pyo.Param(initialize=p.C_pf, units=u.kJ / u.kg / u.K, doc="dry-wood specific heat")
    b.dT_scale = pyo.Param(initialize=p.dT_scale, units=u.K, doc="depression scale of (15)")
    b.p_atm = pyo.Param(initialize=p.p_atm, units=u.Pa, doc="pressure")
    b.t_d = p.t_d

    # --- inputs and disturbances: fixed Vars, so that a loop changes numbers
    b.a_c = pyo.Var(time, initialize=50.0, bounds=(0.0, 100.0), units=PCT,
                    doc="hot-gas flap position reaching the plant, %")
    b.a_f = pyo.Var(time, initialize=50.0, bounds=(0.0, 100.0), units=PCT,
                    doc="ambient-air flap position reaching the plant, %")
    b.q_f = pyo.Var(time, initialize=20.0, units=u.t / u.h, doc="wet fibre flow, t/h")
    b.T_amb = pyo.Var(time, initialize=20.0, units=DEG, doc="ambient temperature, degC")
    b.W_amb = pyo.Var(time, initialize=0.008, units=u.dimensionless,
                      doc="ambient specific humidity W, kg/kg")
    b.T_hot = pyo.Var(time, initialize=330.0, units=DEG, doc="hot-gas temperature, degC")
    b.X0 = pyo.Var(time, initialize=50.0, bounds=(0.0, 95.0), units=PCT,
                   doc="inlet fibre moisture, % wet basis")
    b.X_bias = pyo.Var(time, initialize=0.0, units=PCT,
                       doc="unmodelled moisture entering the cyclone, % (0 in the model; "
                           "estimated by the MHE's disturbance model)")
    for name in INPUTS + DISTURBANCES + ESTIMATED_DISTURBANCES:
        getattr(b, name).fix()

    # --- algebraic variables -----------------------------------------------
    def var(name, units, doc, bounds=(None, None)):
        setattr(b, name, pyo.Var(time, initialize=_GUESS[name], bounds=bounds,
                                 units=units, doc=doc))

    var("E", u.kg / u.s, "evaporated water flow", (None, None))
    var("X", PCT, "fibre moisture at the tube outlet, % wet basis", (0.0, 100.0))
    var("W_out", u.dimensionless, "outlet specific humidity, kg/kg", (1e-6, 0.6))
    var("T_out", DEG, "air temperature at the tube outlet, degC", (0.0, 400.0))
    var("T_wb", DEG, "outlet wet-bulb temperature, degC", (-20.0, 150.0))
    var("T_t", DEG, "tube wall temperature, degC (state)", (-50.0, 400.0))
    var("X_f", PCT, "dry-fibre moisture after the cyclone, % (state, measured)",
        (0.0, 100.0))

    # --- delay: X(t - t_d), explicit ------------------------------------------
    if dynamic:
        b.X_hist = pyo.Var(time, initialize=10.0, units=PCT,
                           doc="X at t - t_d for t - t_d before the horizon start, %")
        b.X_hist.fix()

        @b.Expression(time, doc="X(t - t_d) entering the cyclone, %")
        def X_delayed(b, t):
            t0 = time.first()
            if t - b.t_d < t0 - 1e-6:
                return b.X_hist[t]
            k = time.find_nearest_index(t - b.t_d, tolerance=1e-6)
            if k is None:
                # sample points exist before discretisation; collocation
                # points then map onto collocation points
                raise ValueError(f"the delay t_d = {b.t_d} s must be a multiple of the "
                                 "sample time, so that t - t_d is a point of the horizon")
            return b.X[time.at(k)]

    else:
        @b.Expression(time, doc="steady state: no delay")
        def X_delayed(b, t):
            return b.X[t]

    # --- mixing chamber (4), (5), (13), (14): explicit ----------------------
    @b.Expression(time, doc="(13): air flow into the tube, kg/s")
    def F_in(b, t):
        return b.K_f * (1 - pyo.exp(-7.1 * (b.a_c[t] + b.a_f[t]) / (100 * PCT)))

    @b.Expression(time, doc="(14) with (4): the hot-gas share F_hot / F_in")
    def phi_hot(b, t):
        hot = b.K_T * b.a_c[t] ** 0.5
        return hot / (b.a_f[t] ** 0.5 + hot)

    @b.Expression(time, doc="hot-gas flow, kg/s")
    def F_hot(b, t):
        return b.phi_hot[t] * b.F_in[t]

    @b.Expression(time, doc="(4): ambient-air flow, kg/s")
    def F_amb(b, t):
        return b.F_in[t] - b.F_hot[t]

    @b.Expression(time, doc="(5) divided by F_in: enthalpy of the mixed air, kJ/kg")
    def H_in(b, t):
        W = b.W_amb[t]
        return (1 - b.phi_hot[t]) * _H(b.T_amb[t], W) + b.phi_hot[t] * _H(b.T_hot[t], W)

    @b.Expression(time, doc="(5), (6): air temperature at the tube inlet, degC")
    def T_in(b, t):
        return properties.temperature(b.H_in[t] / (u.kJ / u.kg), b.W_amb[t]) * DEG

    # --- expressions shared by the dynamic and steady-state forms ----------
    @b.Expression(time, doc="(7), air side: humid-air flow at the tube outlet, kg/s")
    def F_out(b, t):
        return b.F_in[t] + b.E[t]

    b.gamma2 = pyo.Expression(expr=0.9 * b.gamma1 + 0.13, doc="(16)")

    @b.Expression(time, doc="dT_M of (9): mean air temperature minus T_t")
    def dT_M(b, t):
        return (b.T_in[t] + b.T_out[t]) / 2 - b.T_t[t]

    @b.Expression(time, doc="Q_T of (9): heat from the air to the tube, kW")
    def Q_T(b, t):
        return u.convert(b.dT_M[t] * b.A * b.U, to_units=u.kW)

    @b.Expression(time, doc="(11): heat through the covering, kW (conduction, then convection)")
    def Q_ins(b, t):
        return u.convert((b.T_t[t] - b.T_amb[t]) * b.A_e / (b.e_wall / b.k + 1 / b.U_e),
                         to_units=u.kW)

    @b.Expression(time, doc="(11): mean temperature of the covering, degC")
    def T_w(b, t):
        return b.T_amb[t] + u.convert(b.Q_ins[t] / (b.A_e * b.U_e), to_units=DEG)

    @b.Expression(time, doc="q_f in kg/s")
    def q_kgps(b, t):
        return u.convert(b.q_f[t], to_units=u.kg / u.s)

    @b.Expression(time, doc="right-hand side of (10): dT_t/dt, K/s")
    def T_t_rhs(b, t):
        return (b.Q_T[t] - b.Q_ins[t]) / b.C_wall

    @b.Expression(time, doc="right-hand side of (12): dX_f/dt, %/s")
    def X_f_rhs(b, t):
        return (b.X_delayed[t] + b.X_bias[t] - b.X_f[t]) / b.tau

    # --- drying tube --------------------------------------------------------
    @b.Constraint(time, doc="(7), water in the fibre, wet basis")
    def tube_water_eqn(b, t):
        q = b.q_kgps[t]
        return (q * b.X0[t] / (100 * PCT)
                == b.E[t] + (q - b.E[t]) * b.X[t] / (100 * PCT))

    @b.Constraint(time, doc="outlet humidity: the evaporated water joins the air")
    def humidity_out_eqn(b, t):
        return b.F_out[t] * b.W_out[t] == b.F_in[t] * b.W_amb[t] + b.E[t]

    @b.Constraint(time, doc="(8) on the wet basis of (7)")
    def tube_energy_eqn(b, t):
        q = b.q_kgps[t]
        x0 = b.X0[t] / (100 * PCT)
        x = b.X[t] / (100 * PCT)
        inflow = (b.F_in[t] * b.H_in[t]
                  + q * ((1 - x0) * b.C_pf + x0 * b.C_pw) * b.T_fin)
        outflow = (b.Q_T[t] + b.F_out[t] * _H(b.T_out[t], b.W_out[t])
                   + q * (1 - x0) * b.C_pf * b.T_out[t]
                   + (q - b.E[t]) * x * b.C_pw * b.T_out[t])
        return (inflow - outflow) / (1000 * u.kW) == 0

    @b.Constraint(time, doc="(15)-(16)")
    def humidity_law_eqn(b, t):
        return (b.X[t] / (100 * PCT)
                == b.gamma1 - b.gamma2 * (b.T_out[t] - b.T_wb[t]) / b.dT_scale)

    if cfg.wet_bulb == "stull":
        @b.Constraint(time, doc="Stull (2011) wet bulb at the outlet")
        def wet_bulb_eqn(b, t):
            T = b.T_out[t] / DEG
            RH = properties.relative_humidity(T, b.W_out[t], b.p_atm / u.Pa)
            return b.T_wb[t] == properties.wet_bulb_stull(T, RH) * DEG
    else:
        @b.Constraint(time, doc="psychrometric wet bulb at the outlet")
        def wet_bulb_eqn(b, t):
            return properties.psychrometric_wet_bulb_residual(
                b.T_out[t] / DEG, b.W_out[t], b.T_wb[t] / DEG, b.p_atm / u.Pa) / 100.0 == 0

    # --- delay, cyclone and wall dynamics -----------------------------------
    if dynamic:
        b.dT_t_dt = DerivativeVar(b.T_t, wrt=time, initialize=0.0, units=u.K / u.s)
        b.dX_f_dt = DerivativeVar(b.X_f, wrt=time, initialize=0.0, units=PCT / u.s)

        @b.Constraint(time, doc="(10)")
        def wall_ode_eqn(b, t):
            return b.dT_t_dt[t] == b.T_t_rhs[t]

        @b.Constraint(time, doc="(12)")
        def cyclone_ode_eqn(b, t):
            return b.dX_f_dt[t] == b.X_f_rhs[t]
    else:
        @b.Constraint(time, doc="(10) at steady state")
        def wall_ode_eqn(b, t):
            return b.T_t_rhs[t] * u.s / u.K == 0

        @b.Constraint(time, doc="(12) at steady state")
        def cyclone_ode_eqn(b, t):
            return b.X_f_rhs[t] * u.s / PCT == 0
    return b
