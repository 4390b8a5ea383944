"""Tube wall of the plant: steel tube under mineral wool, in segments along l.

The same physics as the model's (10)-(11), written per segment ``j`` of
length ``L/n_seg`` (the model has one lumped wall)::

    C_j dT_j/dt = Q_j - (T_j - T_amb) / R_j
    C_j = (m_t C_pt + m_w C_pl) / n_seg
    R_j = (e_t/k_t + e_w/k_w) / A_e,j + 1 / (U_e A_e,j)

``Q_j`` (kW) is the heat the air gave the segment during the sample (from
:mod:`mdfpyomo.plant.tube`); the covering temperature ``T_w`` of (11) is
eliminated as two resistances in series.  Masses follow from the geometry:
``m_t = rho_t pi (D + e_t) e_t L``, ``m_w = rho_w pi (D + 2 e_t + e_w) e_w L``,
``A_e = pi (D + 2 e_t + 2 e_w) L``.  With ``Q_j`` held over the sample the
update is exact::

    T_j(t + dt) = T_ss + (T_j(t) - T_ss) exp(-dt / (R_j C_j)),  T_ss = T_amb + R_j Q_j
"""

from __future__ import annotations

import math

import numpy as np

from mdfpyomo.plant.parameters import WallParameters

#: Conductivity of carbon steel, W/m/K (its resistance is negligible beside the wool's).
K_STEEL = 50.0


class Wall:
    """Segmented tube wall.

    Parameters
    ----------
    p : wall parameters.
    L, D : tube length and inner diameter, m.
    """

    def __init__(self, p: WallParameters, L: float, D: float):
        self.p = p
        self.n = int(p.n_seg)
        m_t = p.rho_t * math.pi * (D + p.e_t) * p.e_t * L
        m_w = p.rho_w * math.pi * (D + 2 * p.e_t + p.e_w) * p.e_w * L
        A_e = math.pi * (D + 2 * p.e_t + 2 * p.e_w) * L
        self.m_t, self.m_w, self.A_e = m_t, m_w, A_e
        #: heat capacity of a segment, kJ/K
        self.C = (m_t * p.C_pt + m_w * p.C_pl) / self.n
        A_ej = A_e / self.n
        #: resistance to ambient of a segment, K/kW
        self.R = 1000.0 * ((p.e_t / K_STEEL + p.e_w / p.k_w) / A_ej + 1.0 / (p.U_e * A_ej))
        self.T = np.zeros(self.n)

    def steady(self, Q_seg: np.ndarray, T_amb: float) -> np.ndarray:
        """Segment temperatures (degC) at which the loss to ambient equals ``Q_seg`` (kW)."""
        return T_amb + self.R * np.asarray(Q_seg, dtype=float)

    def advance(self, Q_seg: np.ndarray, T_amb: float, dt: float) -> None:
        """Advance the segment temperatures over ``dt`` s with ``Q_seg`` (kW) held."""
        T_ss = self.steady(Q_seg, T_amb)
        self.T = T_ss + (self.T - T_ss) * math.exp(-dt / (self.R * self.C))

    def loss(self, T_amb: float) -> float:
        """Heat lost to ambient now, kW."""
        return float(np.sum((self.T - T_amb) / self.R))
