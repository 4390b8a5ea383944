"""The MHE's parameter priors from a fit: the estimate, its (HAC) standard error and the bounds.

``mdfpyomo fit --out FIT.json`` reports every estimated parameter as
``parameters.NAME = {value, std, ci95}`` (the std of the interval method,
HAC by default: docs/estimation.md).  The MHE (:mod:`mdfpyomo.estimation.mhe`)
adds for each parameter theta it estimates the term::

    ((theta - theta_c) / (kappa std_fit))^2

to its arrival cost beside the random walk ((theta - theta_prev) / sigma_rw)^2,
and bounds theta to::

    max(theta_c - z_b kappa std_fit, theta_c / r_b) <= theta <= min(theta_c + z_b kappa std_fit, r_b theta_c)

theta_c is the controller's own value of the parameter (the parameter file
it runs on; for the shipped default that file *is* the fit's estimate), so
that an override (``loop --set tau=...``, the robustness family) moves the
prior with the model it tests; std_fit is the fit's.  A parameter set that
shares no value with the report (another model, e.g. the nominal file)
gets no priors: the report does not describe it.  kappa
(``prior_scale``), z_b (``bound_std``) and r_b (``bound_ratio``) are
:class:`mdfpyomo.estimation.mhe.MHEConfig` fields.

The prior makes the parameter a mean-reverting walk around the fit: the
data of a window move it as far as they are informative, and a parameter
the window cannot tell apart from the disturbance model returns to the fit
instead of wandering (docs/estimation.md, "The MHE's priors").
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

from mdfpyomo.parameters import DATA_DIR, ParameterError

log = logging.getLogger("mdfpyomo.estimation")

#: The fit report of the shipped controller parameters
#: (data/parameters/fitted_pde.toml was written by the same fit).
DEFAULT_FIT_REPORT = DATA_DIR / "parameters" / "fitted_pde.fit.json"


@dataclass(frozen=True)
class ParameterPrior:
    """One parameter's prior: the fit's estimate and standard error, paper units."""

    name: str
    value: float
    std: float


@dataclass(frozen=True)
class Bounds:
    """Lower and upper bound of one estimated parameter, paper units."""

    lower: float
    upper: float


def read_fit_priors(path: str | Path) -> dict[str, ParameterPrior]:
    """The estimate and standard error of every parameter of a fit report.

    Parameters
    ----------
    path : a FIT.json written by ``mdfpyomo fit --out``.

    Returns
    -------
    name -> :class:`ParameterPrior` for each parameter with a finite,
    positive ``std`` (f_s, a bracket without a std, is left out).

    Raises
    ------
    ParameterError
        One line naming the file (and the parameter) for a missing or
        malformed report.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ParameterError(f"{path}: no such fit report") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: not a fit report (not valid JSON: {exc})") from None
    table = doc.get("parameters") if isinstance(doc, dict) else None
    if not isinstance(table, dict):
        raise ParameterError(f"{path}: not a fit report (no 'parameters' table)")
    out = {}
    for name, row in table.items():
        if not isinstance(row, dict) or "value" not in row:
            raise ParameterError(f"{path}: parameters.{name} has no 'value'")
        value, std = row.get("value"), row.get("std")
        if std is None:
            continue
        try:
            value, std = float(value), float(std)
        except (TypeError, ValueError):
            raise ParameterError(f"{path}: parameters.{name}: value or std is not a number") \
                from None
        if not (math.isfinite(value) and math.isfinite(std)) or std <= 0:
            continue
        out[name] = ParameterPrior(name, value, std)
    return out


def prior_bounds(center: float, std: float, bound_std: float, bound_ratio: float) -> Bounds:
    """Bounds of an estimated parameter around its prior centre (module docstring).

    Parameters
    ----------
    center : theta_c, the controller's value (paper units).
    std : the prior's standard deviation kappa std_fit (paper units).
    bound_std : z_b, the bounds' distance in prior standard deviations.
    bound_ratio : r_b > 1, the bounds never leave [theta_c / r_b, r_b theta_c]
        (for a positive theta_c).
    """
    lo, hi = center - bound_std * std, center + bound_std * std
    if center > 0 and bound_ratio > 1:
        lo, hi = max(lo, center / bound_ratio), min(hi, center * bound_ratio)
    return Bounds(float(lo), float(hi))


def report_applies(fit: dict, params) -> bool:
    """Whether a fit report describes this parameter set: it shares at least one value with it.

    A parameter file written by ``fit --out-params`` holds the report's
    estimates; overriding some of them (``--set``, the robustness family)
    keeps the others, X0 among them.  A set that shares none (e.g. the
    hand-picked nominal file) is another model, and the report's intervals
    say nothing about it.
    """
    from mdfpyomo.parameters import parameter_names

    return any(math.isclose(float(params.get(n)), p.value, rel_tol=1e-9, abs_tol=0.0)
               for n, p in fit.items() if n in parameter_names())


def parameter_priors(params, theta, fit_report, prior_scale: float, bound_std: float,
                     bound_ratio: float) -> tuple[dict, dict]:
    """Centre and deviation of each estimated parameter's prior, and its bounds.

    Parameters
    ----------
    params : the controller's :class:`mdfpyomo.parameters.Parameters`
        (the centres theta_c); if the report does not describe them
        (:func:`report_applies`), there are no priors.
    theta : names of the parameters the MHE estimates.
    fit_report : FIT.json path, or None (no priors).
    prior_scale, bound_std, bound_ratio : kappa, z_b and r_b (module docstring).

    Returns
    -------
    (priors, bounds): name -> (theta_c, kappa std_fit) and name ->
    :class:`Bounds`, for each name of ``theta`` the report gives a std.
    """
    if fit_report is None:
        return {}, {}
    fit = read_fit_priors(fit_report)
    if not report_applies(fit, params):
        log.warning("%s shares no value with the controller's parameters: the MHE runs "
                    "without the fit's priors", fit_report)
        return {}, {}
    priors, bounds = {}, {}
    for n in theta:
        if n in fit:
            centre = float(params.get(n))
            std = prior_scale * fit[n].std
            priors[n] = (centre, std)
            bounds[n] = prior_bounds(centre, std, bound_std, bound_ratio)
    return priors, bounds
