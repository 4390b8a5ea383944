"""What the log fit estimates and how: its configuration and the X0 segments.

:class:`FitConfig` names the unknowns theta (from :data:`ESTIMABLE`), the
hold-out, the noise levels sigma_y of the weights 1/sigma_y^2, the X0
model, the interval method and the Ipopt options of
:func:`mdfpyomo.estimation.fit.fit_log`; :class:`BootstrapConfig` the
moving-block bootstrap's settings (:mod:`mdfpyomo.estimation.bootstrap`).

The X0 segments (:func:`x0_segment_bounds`): over the fitted part [0, t_e],
t_e = (n_fit - 1) 5 s (at least one sample), the unmeasured inlet moisture is
piecewise constant, X0(t) = X0_j for t in [e_j, e_(j+1)), with the edges

- constant X0: e = (0, t_e);
- ``x0_breaks`` b_1 < ... < b_m (all inside (0, t_e)): e = (0, b_1, ..., b_m, t_e);
- ``x0_segments`` = S: e_j = t_e j / S, j = 0..S;
- ``x0_segment`` = L s: e_j = min(j L, t_e), j = 0..ceil(t_e / L).

Sample k belongs to the segment holding k 5 s (its inputs hold over
(t_k, t_k+1]); the hold-out rows after t_e take the last segment's X0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mdfpyomo.logs import MEASUREMENT_NOISE_STD, OUTPUT_COLUMNS, SAMPLE_TIME
from mdfpyomo.model.dryer import PARAMETER_VARS, DryerConfig
from mdfpyomo.parameters import ParameterError

#: Parameters the fit can estimate: the dryer block's parameter Vars, the
#: unmeasured inlet moisture X0 and the flap stiction f_s.
ESTIMABLE = PARAMETER_VARS + ("X0", "f_s")
#: The paper's unknowns (section II-A).
DEFAULT_PARAMS = ("K_f", "K_T", "gamma1")
#: The measured outputs y of the residuals (log columns).
OUTPUTS = OUTPUT_COLUMNS

#: Interval methods of ``FitConfig.intervals`` (docs/estimation.md, "Uncertainty").
INTERVAL_METHODS = ("hessian", "hac", "bootstrap")


@dataclass(frozen=True)
class BootstrapConfig:
    """Moving-block bootstrap of the fit (:mod:`mdfpyomo.estimation.bootstrap`).

    Attributes
    ----------
    n_boot : number of refits (>= 2).
    block_s : block length, s; None: the HAC bandwidth (L + 1 samples).
    seed : seed of the block draws; replicate i uses ``default_rng([seed, i])``.
    workers : dask LocalCluster processes (None: min(n_boot, CPUs)); 0 refits
        in this process.
    scheduler : address of an existing dask scheduler (then ``workers`` is ignored).
    """

    n_boot: int = 50
    block_s: float | None = None
    seed: int = 0
    workers: int | None = None
    scheduler: str | None = None

    def __post_init__(self):
        if not self.n_boot >= 2:
            raise ParameterError(f"--boot must be at least 2, got {self.n_boot}")
        if self.block_s is not None and not self.block_s >= SAMPLE_TIME:
            raise ParameterError(f"--block must be at least one sample, {SAMPLE_TIME:g} s")
        if self.workers is not None and self.workers < 0:
            raise ParameterError("--workers must be >= 0")


@dataclass(frozen=True)
class FitConfig:
    """What to estimate and how.

    Attributes
    ----------
    params : names to estimate, from :data:`ESTIMABLE`.
    holdout : fraction (0 <= holdout < 1) of the log, at its end, kept out of
        the fit and predicted.
    sigma : measurement noise standard deviation per output (log units:
        degC, kg/s, %); the weights are 1/sigma^2.
    x0 : the unmeasured inlet moisture X0: ``"constant"`` (default) estimates
        one constant over the log, ``"nominal"`` holds it at the operating
        point's value (or at a ``fixed`` X0).  ``X0`` in ``params`` means
        ``"constant"`` too.
    x0_segment : with X0 estimated: None for a constant X0, or the
        length of the segments over which X0 is piecewise constant, s.
    x0_segments : X0 piecewise constant over this many equal segments of the
        fitted part (instead of ``x0_segment``).
    x0_breaks : X0 piecewise constant, stepping at these times (s from the
        log's first row) (instead of the two above).
    intervals : how the intervals are computed: ``"hessian"`` (reduced
        Hessian, white noise), ``"hac"`` (sandwich with the residuals'
        autocorrelation) or ``"bootstrap"`` (moving-block bootstrap).
    bootstrap : settings of the bootstrap.
    solver_options : extra Ipopt options (name, value) pairs.
    dryer : dryer block options.
    """

    params: tuple = DEFAULT_PARAMS
    holdout: float = 0.0
    sigma: tuple = tuple(MEASUREMENT_NOISE_STD.items())
    x0: str = "constant"
    x0_segment: float | None = None
    x0_segments: int | None = None
    x0_breaks: tuple = ()
    intervals: str = "hac"
    bootstrap: BootstrapConfig = BootstrapConfig()
    solver_options: tuple = ()
    dryer: DryerConfig = DryerConfig()

    @property
    def x0_piecewise(self) -> bool:
        """Whether X0 is piecewise constant (any of the three segment options)."""
        return (self.x0_segment is not None or self.x0_segments is not None
                or bool(self.x0_breaks))

    def __post_init__(self):
        if len(set(self.params)) != len(self.params):
            raise ParameterError(f"a parameter is named twice in {list(self.params)}")
        for name in self.params:
            if name not in ESTIMABLE:
                raise ParameterError(f"cannot estimate {name!r}; estimable: "
                                     f"{', '.join(ESTIMABLE)}")
        if not 0.0 <= self.holdout < 1.0:
            raise ParameterError(f"--holdout must be a fraction in [0, 1), got {self.holdout:g}")
        sig = dict(self.sigma)
        for o in OUTPUTS:
            if o not in sig or not sig[o] > 0:
                raise ParameterError(f"noise level of {o} must be positive")
        if self.x0 not in ("constant", "nominal"):
            raise ParameterError(f"x0 must be 'constant' or 'nominal', not {self.x0!r}")
        if self.x0_segment is not None and not self.x0_segment >= SAMPLE_TIME:
            raise ParameterError(f"--x0-segment must be at least {SAMPLE_TIME:g} s")
        given = [name for name, v in (("--x0-segment", self.x0_segment),
                                      ("--x0-segments", self.x0_segments),
                                      ("--x0-breaks", self.x0_breaks or None)) if v is not None]
        if len(given) > 1:
            raise ParameterError(f"{given[0]} and {given[1]} both set the X0 segments: give one")
        if self.x0_segments is not None and not self.x0_segments >= 1:
            raise ParameterError(f"--x0-segments must be at least 1, got {self.x0_segments}")
        br = list(self.x0_breaks)
        if any(not b > 0 for b in br) or any(b2 <= b1 for b1, b2 in zip(br, br[1:])):
            raise ParameterError(f"--x0-breaks must be increasing times > 0 s, got "
                                 f"{','.join(f'{b:g}' for b in br)}")
        if self.intervals not in INTERVAL_METHODS:
            raise ParameterError(f"intervals must be one of {', '.join(INTERVAL_METHODS)}, "
                                 f"not {self.intervals!r}")


def x0_segment_bounds(cfg: FitConfig, t_fit_end: float) -> list[tuple[float, float]]:
    """The X0 segments (start, end), s from the log's first row, over the fitted part.

    One segment [0, t_fit_end] for a constant X0 (edges in the module docstring).

    Parameters
    ----------
    cfg : the fit's configuration (``x0_breaks``, ``x0_segments``, ``x0_segment``).
    t_fit_end : time of the last fitted row, s from the log's first row.

    Returns
    -------
    list of (start, end) pairs, s, covering [0, max(t_fit_end, 5 s)] in order.

    Raises
    ------
    ParameterError
        If a break of ``x0_breaks`` is not inside the fitted part.
    """
    t_end = max(t_fit_end, SAMPLE_TIME)
    if cfg.x0_breaks:
        late = [b for b in cfg.x0_breaks if b >= t_end]
        if late:
            raise ParameterError(f"--x0-breaks {late[0]:g} s is not inside the fitted part "
                                 f"of the log (0..{t_end:g} s)")
        edges = [0.0, *map(float, cfg.x0_breaks), t_end]
    elif cfg.x0_segments is not None:
        edges = [t_end * k / cfg.x0_segments for k in range(cfg.x0_segments + 1)]
    elif cfg.x0_segment is not None:
        n_seg = max(1, int(math.ceil(t_end / cfg.x0_segment - 1e-9)))
        edges = [min(k * cfg.x0_segment, t_end) for k in range(n_seg + 1)]
    else:
        edges = [0.0, t_end]
    return list(zip(edges[:-1], edges[1:]))


__all__ = ["BootstrapConfig", "DEFAULT_PARAMS", "ESTIMABLE", "FitConfig", "INTERVAL_METHODS",
           "OUTPUTS", "x0_segment_bounds"]
