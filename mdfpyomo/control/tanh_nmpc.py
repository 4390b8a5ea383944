"""Problem (17) with the smoothed stiction model (2)-(3) as constraints (``--method tanh-model``).

The same problem (17) and kept NLP as :class:`mdfpyomo.control.nmpc.NMPC`;
the dryer's flap position during sample k is u_a(min(k, H_c)) of
:mod:`mdfpyomo.stiction.tanh_model` (commands u(0..H_c-1), u_s as move H_c,
u_a(-1) the measured position), solved by cyipopt like the smooth methods.
"""

from __future__ import annotations

from mdfpyomo.control.mip_nmpc import modelled_position
from mdfpyomo.control.nmpc import FLAPS, NMPC, NMPCConfig
from mdfpyomo.model.dryer import DryerConfig
from mdfpyomo.parameters import Parameters
from mdfpyomo.stiction.tanh_model import TanhModelConfig, build_tanh_model


class TanhNMPC(NMPC):
    """Problem (17) with (2)-(3) in the applied link.

    Parameters
    ----------
    params, cfg, dryer_cfg : as :class:`NMPC`.
    tanh : f_s and tau of (2)-(3).
    """

    def __init__(self, params: Parameters, cfg: NMPCConfig = NMPCConfig(),
                 dryer_cfg: DryerConfig = DryerConfig(), tanh: TanhModelConfig = TanhModelConfig()):
        self.tanh = tanh
        super().__init__(params, cfg, dryer_cfg)

    def _applied(self, m, i, k):
        """The position u_a(min(k, H_c)) of (2)-(3)."""
        return modelled_position(m, self.cfg.H_c, i, k, build_tanh_model, self.tanh)

    def initialise(self, positions: dict, disturbances: dict, estimates: dict) -> None:
        """As :meth:`NMPC.initialise`, with the flaps at rest (eta = 1) at their positions."""
        super().initialise(positions, disturbances, estimates)
        st = self.m.stick
        for i in FLAPS:
            for k in st.moves:
                st.u_a[i, k].set_value(positions[i])
                st.eta[i, k].set_value(1.0)
