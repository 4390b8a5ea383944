"""The f_s interval from the spread of f_s between blocks of one log.

A log is a few hours of a valve; the f_s of its other logs differs by more
than the profile interval of one log admits (docs/stiction-id.md, "Intervals
across logs of one valve").  What one log can show of that variability is how
much its own stretches disagree.  The fitted samples k = 1..N of the log are
cut into B contiguous blocks b (``blocks``, at least ``min_block`` samples
each), and the whole log's profile is split by block: with e_f(k) the
whitened residuals of the profile's fit at band f (everything else at its
optimum for f over the whole log),

    S_b(f) = sum_{k in block b} e_f(k)^2,     sum_b S_b(f) = SSE(f),

so no fit is repeated: each block gets the band its own samples prefer,

    f_b = argmin_{f > 0} S_b(f)                        (on the profile's f grid).

f_s is a scale (a valve's bands across days spread by a factor, 0.84..8.48 %
on one valve), so the blocks are compared in logs, l_b = ln f_b, and the
interval is the t-interval over blocks of Ibragimov and Mueller (2010)
(estimates on B groups, a t-test with B - 1 degrees of freedom; valid
under dependence within a block and different variances between blocks, for
nearly independent block estimates: here they share the whole log's process
fit, which keeps the interval cheap):

    lbar = mean_b l_b,   s^2 = sum_b (l_b - lbar)^2 / (B - 1),
    [exp(lbar - t s / sqrt(B)),  exp(lbar + t s / sqrt(B))],   t = t_{B-1}(1 - alpha/2),

and the reported interval is its union with the profile's (and the
Newey-West one's), so it is never narrower than before.  Where all blocks
prefer one band (s = 0) that adds nothing.

Two variants, measured against it in docs/stiction-id.md and not the default:

- ``method="jackknife"``: the delete-one-block bands
  l_(-b) = ln argmin_f (SSE(f) - S_b(f)), the jackknife variance
  (B - 1) / B sum_b (l_(-b) - mean)^2 for s^2 / B, centred on ln f^ (the jackknife
  variance is not consistent for an argmin of a piecewise-constant profile,
  as for a sample median);
- ``method="refit"``: each block's band with the process refitted on the
  block alone (the whole log's lag and dead time held), f_b = argmin_f SSE_b(f).

Where the drifting-load model (:mod:`mdfpyomo.loopid.load_score`) gives the loop's
f_s, the blocks split that model's profile SSE_a(f) the same way, with e_f(k)
the whitened residuals of its best noise configuration and (lag, d) at f
(``widen(..., load_fit=)``).  Where another band than the split profile's
minimiser f^ is reported (He's f_s), the interval, a spread in ratios, is
scaled by f_s / f^.

The default costs one residual series per profile point (no fit): about
0.1-0.2 s of CPU on a 751-sample log, on a loop found sticky only.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from scipy.stats import t as student_t


#: Blocks a log is cut into (chosen before looking at the development logs:
#: 150 samples of a 751-sample log, the MILP window's length; docs/stiction-id.md).
BLOCKS = 5
#: Fewest samples in a block (fewer blocks on a short log; none below two blocks).
MIN_BLOCK = 100
#: How the blocks' bands make the interval.
METHODS = ("blocks", "refit", "jackknife")


def block_sse(prof: dict, fitter, blocks: int = BLOCKS,
              min_block: int = MIN_BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """The profile split by block: S_b(f) of the module docstring.

    Parameters
    ----------
    prof : f_s (OP units) -> (SSE, params), the whole log's profile
        (:func:`mdfpyomo.loopid.identify.profile_fs`), f_s = 0 included.
    fitter : the profile's inner fit (``residuals(params)`` gives e_f(k)).
    blocks : B, the number of contiguous blocks wanted.
    min_block : fewest samples in a block; B is lowered to fit.

    Returns
    -------
    (fs, S): the positive bands of the profile, sorted (OP units), and S[b, j] =
    S_b(fs[j]) (PV units squared); S has 0 rows when the log is too short for
    two blocks.
    """
    fs = np.array(sorted(f for f in prof if f > 0))
    n = int(fitter.n)
    nb = min(int(blocks), n // max(int(min_block), 1))
    if nb < 2 or not len(fs):
        return fs, np.empty((0, len(fs)))
    edges = np.linspace(0, n, nb + 1).round().astype(int)
    S = np.empty((nb, len(fs)))
    cache = {}
    for j, f in enumerate(fs):
        p = prof[f][1]
        # neighbouring bands often share one fit (the profile is piecewise constant)
        key = tuple((k, tuple(v) if isinstance(v, (list, tuple)) else v)
                    for k, v in sorted(p.items()) if k != "f_s") + (
            fitter.positions(p["f_s"], p["s0"], p.get("f_d", 0.0)).tobytes(),)
        if key not in cache:
            e2 = fitter.residuals(p) ** 2
            cache[key] = np.add.reduceat(e2, edges[:-1])
        S[:, j] = cache[key]
    return fs, S


def block_interval(prof: dict, fitter, level: float = 0.95, blocks: int = BLOCKS,
                   method: str = "blocks",
                   min_block: int = MIN_BLOCK) -> tuple[float, float, np.ndarray]:
    """The interval of f_s from the spread of the blocks' bands (module docstring).

    Parameters
    ----------
    prof, fitter : the whole log's profile and its inner fit (:func:`block_sse`).
    level : confidence level.
    blocks : B.
    method : ``blocks`` (the t-interval over the blocks' own bands), ``refit``
        (the same with the process refitted on each block) or ``jackknife``
        (delete-one-block).
    min_block : fewest samples in a block.

    Returns
    -------
    (lo, hi, f_b): the interval and the blocks' bands (OP units; for
    ``jackknife`` the delete-one-block bands); (nan, nan, empty) when the log
    is too short for two blocks.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use {', '.join(METHODS)}")
    fs, S = block_sse(prof, fitter, blocks, min_block)
    nb = S.shape[0]
    if nb < 2:
        return math.nan, math.nan, np.empty(0)
    t = float(student_t.ppf(0.5 + level / 2, nb - 1))
    if method in ("blocks", "refit"):
        f_b = fs[np.argmin(S, axis=1)] if method == "blocks" else refit_bands(prof, fitter, fs, nb)
        lb = np.log(f_b)
        centre, half = lb.mean(), t * lb.std(ddof=1) / math.sqrt(nb)
    else:
        total = S.sum(axis=0)
        f_b = fs[np.argmin(total[None, :] - S, axis=1)]
        lb = np.log(f_b)
        centre = math.log(fs[np.argmin(total)])
        half = t * math.sqrt((nb - 1) / nb * float(((lb - lb.mean()) ** 2).sum()))
    return float(math.exp(centre - half)), float(math.exp(centre + half)), f_b


def widen(res, prof: dict, fitter, span: float, level: float = 0.95,
          blocks: int = BLOCKS, load_fit=None) -> None:
    """Widen a sticky loop's reported interval to hold :func:`block_interval`'s.

    Parameters
    ----------
    res : the loop's :class:`mdfpyomo.loopid.identify.Identification` (f_s, f_s_lo,
        f_s_hi in % of span; changed in place).  Left alone unless ``res.sticky``.
    prof, fitter : the grid's model (1) profile of the whole log and its inner fit.
    span : OP span, OP units.
    level : confidence level.
    blocks : B.
    load_fit : the drifting-load model's fit (:class:`mdfpyomo.loopid.load_score.LoadFit`)
        where it gave the loop's f_s: the blocks then split its own profile
        (:func:`load_model_profile`) instead of the grid's.

    The blocks' interval is a spread in ratios about the minimiser f^ of the
    profile they split, so it is scaled by f_s / f^: where He's model replaced
    model (1) (``res.f_s`` is He's band), and where the blocks split the grid's
    profile while another model gave f_s.  A note names the blocks' bands.
    """
    if not (res.sticky and math.isfinite(res.f_s) and res.f_s > 0):
        return
    if load_fit is not None:
        prof, fitter = load_model_profile(load_fit, prof, fitter)
    f_ref = min(prof, key=lambda f: prof[f][0])
    if not f_ref > 0:
        return
    lo, hi, f_b = block_interval(prof, fitter, level, blocks)
    if not len(f_b):
        return
    scale = res.f_s / f_ref
    res.f_s_lo = min(res.f_s_lo, lo * scale)
    res.f_s_hi = max(res.f_s_hi, hi * scale)
    res.notes.append("f_s of the log's blocks " + ", ".join(f"{100 * f / span:.3g}" for f in f_b)
                     + " % (model (1); interval over blocks)")


class _LoadModelResiduals:
    """The drifting-load model (:mod:`mdfpyomo.loopid.load_score`) as an inner fit:
    ``residuals(p)`` the whitened residuals of its best (noise configuration, lag, d)
    for the positions of p, as its SSE_a sums them."""

    def __init__(self, load_fit, fitter):
        self.model, self.fitter, self.n = load_fit.model, fitter, int(load_fit.n)

    def positions(self, f_s: float, s0: float, f_d: float = 0.0) -> np.ndarray:
        return self.fitter.positions(f_s, s0, f_d)

    def residuals(self, p: dict) -> np.ndarray:
        return self.model.residuals(self.positions(p["f_s"], p["s0"], p.get("f_d", 0.0)))


def load_model_profile(load_fit, prof: dict, fitter) -> tuple[dict, object]:
    """(profile, inner fit) of the drifting-load model for :func:`block_sse`.

    The profile is ``load_fit.profile`` (f_s -> SSE_a) at the start positions the
    grid chose (as :func:`mdfpyomo.loopid.load_score.load_fit` plays them).
    """
    out = {f: (float(sse), {"f_s": f, "s0": prof[f][1]["s0"] if f > 0 else 0.0})
           for f, sse in load_fit.profile.items() if f in prof}
    return out, _LoadModelResiduals(load_fit, fitter)


def refit_bands(prof: dict, fitter, fs: np.ndarray, blocks: int) -> np.ndarray:
    """Each block's band with the process refitted on the block alone.

    The whole log's best lag and dead time are held; everything else the
    inner fit chooses (start position, noise model, gain, constants, PV lags,
    disturbance) is fitted on the block's samples, at every band ``fs`` (OP units).
    """
    p = prof[min(prof, key=lambda f: prof[f][0])][1]
    cfg = dataclasses.replace(fitter.cfg, delays=(p["d"],),
                              lags=(p["lag"],) if math.isfinite(p["lag"]) else fitter.cfg.lags)
    edges = np.linspace(0, len(fitter.u), blocks + 1).round().astype(int)
    out = []
    for a, b in itertools.pairwise(edges):
        fb = type(fitter)(fitter.u[a:b], fitter.y[a:b], fitter.ts, fitter.kind, cfg,
                          fitter.D[a:b])
        out.append(fs[int(np.argmin([fb.best(float(f))[0] for f in fs]))])
    return np.array(out)
