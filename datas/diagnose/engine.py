"""The diagnosis: detect, locate, rank, fit and check candidate missing physics.

The method is the statistical local approach of structural health monitoring (Doehler,
Mevel & Zhang 2016) on simulated moments (McFadden 1989; Wood 2010), as
diagnosis-notes.md lays out:

1. **Detect and locate.** The recording's summary statistics ``r`` are compared with an
   ensemble of baseline simulations configured from the recording: per statistic a
   z-score against the ensemble's mean and spread, and a robust (Huber) loss over all of
   them. The loss is judged against the null of sim against sim (each ensemble member
   against the others), so a flight the baseline explains is consistent, and no mismatch
   is called on one statistic alone.
2. **Isolate.** Each candidate effect's signature is the change of the ensemble mean for
   a secant step of its parameter, with the same seeds (common random numbers), in
   units of the ensemble spread. Each candidate's best scale along its signature and the
   loss it leaves rank them; signatures' cosines say which are confounded.
3. **Quantify and check.** The best candidates are fitted by re-simulating at the
   linear estimate and refining along the chords between the simulated points (up to
   three ensembles), each statistic weighed by its spread at the first of them (two-step
   GMM); the stated uncertainty is the scatter of the same fit on the null's
   members where that exceeds the curvature's figure; every fit is checked leave one
   segment out (real physics transfers across tether lengths, a fudge does not): the
   first effect must improve all held-out segments but one (by ``heldout_min_gain``) and
   their total, and (unless a test of its own found it) move its parameter by more than
   ``min_first_z`` stated uncertainties. A second effect is added greedily when it lowers
   the BIC, improves every held-out segment and moves its parameter by more than
   ``min_further_z`` stated uncertainties: it fits what the first left, where a fudge is
   likeliest.

The engine knows nothing of aerostats: it asks a :class:`SummarySource` for the
summaries of ensembles at given effect settings, so the same code runs on the real
simulator and on toy models in the tests.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pandas as pd
from scipy.optimize import minimize, minimize_scalar
from scipy.stats import f as f_dist

from datas.diagnose.effects import EFFECTS, EffectSpec

__all__ = [
    "SummarySource",
    "EngineConfig",
    "Ensemble",
    "Mismatch",
    "Candidate",
    "Chosen",
    "DiagnosisResult",
    "run_diagnosis",
    "huber",
]

Settings = dict[str, dict[str, float]]  # effect id -> {parameter: value}


class SummarySource(Protocol):
    """What the engine needs: ensembles of summary statistics at effect settings.

    ``summaries(settings, seeds)`` returns one Series (statistic key -> value) per seed;
    the same seed must give the same random inputs whatever the settings (common random
    numbers). ``segment_of(key)`` gives the segment (tether length) a key belongs to. A
    source may also have ``summaries_many(requests)``, the ensembles of several
    ``(settings, seeds)`` at once (run side by side); without it they are asked in turn.
    A source whose members draw their conditions may list in ``conditions`` the settings
    that shift each condition by one sampling error (the directional test's nuisance
    directions); without it the signatures are tested as they are.
    """

    def summaries(self, settings: Settings, seeds: Sequence[int]) -> list[pd.Series]: ...

    def segment_of(self, key: str) -> float: ...


def _summaries_many(
    source: SummarySource, requests: Sequence[tuple[Settings, Sequence[int]]]
) -> list[list[pd.Series]]:
    many = getattr(source, "summaries_many", None)
    if many is not None:
        return many(requests)
    return [source.summaries(settings, seeds) for settings, seeds in requests]


_SCALE_GRID = 41  # grid points over an effect's box before the scale's line search


def huber(z: np.ndarray, c: float, clip: float = 6.0) -> np.ndarray:
    """Huber's loss, z^2 inside |z| <= c and linear beyond, held constant past ``clip``.

    The cap keeps one statistic far out (a statistic that one event sets) from deciding
    alone: no statistic weighs more than 2 c clip - c^2.
    """
    a = np.minimum(np.abs(z), clip)
    return np.where(a <= c, a * a, 2 * c * a - c * c)


@dataclass(frozen=True)
class EngineConfig:
    """The diagnosis's statistical choices.

    ``seeds`` is the ensemble size for detection and fits, ``signature_seeds`` for the
    signatures (common random numbers make a few enough); ``huber_c`` bounds each
    statistic's weight. With ``two_step_weights`` a fit weighs each statistic by its
    spread at the fit's first estimate, not the baseline's (an effect can make some
    statistics far noisier than the baseline has them).

    A mismatch is one of three tests against the sim-against-sim
    null: the whole loss beyond ``null_factor`` times the null's median, or the largest
    ``top_m`` z^2 beyond ``top_factor`` times the null's largest, each with at least
    ``min_flagged`` statistics beyond ``z_flag``; or the loss one effect's signature
    explains beyond ``signature_factor`` times the most the null's members get from any
    signature, or beyond what the same signature explains of the null at a family-wise
    ``effect_alpha`` (the directional test of the local approach: an effect moves many
    statistics a little, coherently).

    The directional test is judged effect by effect too because the members' own sampling
    errors (each draws its U10 and m) move the mean geometry along the drag, shear and
    turbulence signatures: those explain up to about 100 of a null member, while a
    signature no nuisance shares (a wandering direction moving the vanes and the aerostat's
    slow swing together) explains at most about 15. So each signature is first made
    orthogonal to the directions in which the conditions' draws move the statistics (U10,
    m and I shifted by one sampling error, with common random numbers), and the test is on
    the square of the recording's (capped) z-scores projected on what is left. Over flights
    the baseline explains that projection is about Gaussian with a variance ``c``, which the
    null estimates: the base members each against the others, and ``null_extra`` more
    members (new seeds) against the whole ensemble, as the recording is. With n of them the
    square is at most c times F(1, n) (a ratio of chi-squares), and its quantile at
    ``effect_alpha`` over the effects is the threshold: about 16.5 c for 8 + 8 members at
    1 %, 26 c without the extra 8, with c at least 1 (the variance of one z-score). A
    signature carried by one statistic has no test of its own (see
    :func:`_directional_test`). The test is run, and its simulations spent, only where the
    other three find no mismatch. ``effect_alpha`` over the effects is also the level of an
    exact test of the recording alone (see :func:`run_diagnosis`). (A threshold of 1.5
    times the null members' largest would fire on a third of the flights the baseline
    explains over eleven effects: the largest of a few is a poor estimate of the tail.)

    "The null's largest" of the top and signature tests is the expected largest of
    ``null_max_of`` members drawn from the null's (:func:`expected_max`): the factors were
    set at 8 seeds, and the largest of a bigger ensemble's members is bigger (on one
    flight the signature threshold was 170 at 8 seeds and 234 at 12; 200 by this rule).
    """

    seeds: int = 12
    signature_seeds: int = 6
    huber_c: float = 3.0
    z_flag: float = 4.0
    min_flagged: int = 2
    null_factor: float = 2.0
    max_candidates_fitted: int = 3
    max_effects: int = 2
    refine_iterations: int = 3
    #: further ensembles a fit may spend while its answer lies beyond the simulated points
    refine_beyond: int = 1
    two_step_weights: bool = True
    heldout_min_gain: float = 0.05
    min_relative_gain: float = 0.3
    min_further_z: float = 2.0
    #: the same of the first effect, where no test of its own found it (0: none asked)
    min_first_z: float = 2.0
    top_m: int = 6
    top_clip: float = 8.0
    top_factor: float = 1.5
    signature_factor: float = 1.5
    effect_alpha: float = 0.01
    null_extra: int = 8
    null_max_of: int = 8
    seed0: int = 1000
    effects: tuple[str, ...] = tuple(EFFECTS)


@dataclass
class Ensemble:
    """Summaries of an ensemble: ``values`` (members x statistics) over ``keys``."""

    settings: Settings
    keys: list[str]
    values: np.ndarray

    @classmethod
    def from_series(cls, settings: Settings, series: list[pd.Series], keys: list[str]) -> Ensemble:
        v = np.array([[s.get(k, np.nan) for k in keys] for s in series], dtype=float)
        return cls(settings, keys, v)

    @property
    def mean(self) -> np.ndarray:
        return np.nanmean(self.values, axis=0)

    @property
    def sd(self) -> np.ndarray:
        return np.nanstd(self.values, axis=0, ddof=1)


@dataclass(frozen=True)
class Mismatch:
    segment_m: float
    channel: str
    statistic: str
    band_hz: tuple[float, float] | None
    recorded: float
    simulated: float
    z: float
    key: str


@dataclass(frozen=True)
class Candidate:
    effect: str
    score: float  # fraction of the robust loss its signature explains
    params: dict[str, float]  # linear estimate
    a: float


@dataclass(frozen=True)
class Chosen:
    effect: str
    params: dict[str, float]
    uncertainty: dict[str, float]
    a: float
    #: per held secondary parameter: its ``range`` (low, high) and the primary's value the
    #: fit would give at each end (``primary``), which the uncertainty allows for
    held: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)


@dataclass
class DiagnosisResult:
    verdict: str
    loss: float
    null_losses: list[float]
    threshold: float
    z: dict[str, float]
    tests: dict[str, dict[str, float]]
    mismatches: list[Mismatch]
    candidates: list[Candidate]
    chosen: list[Chosen]
    confounded: list[tuple[str, str, float]]
    fit: dict[str, object]
    z_after: dict[str, float] = field(default_factory=dict)
    #: per effect, the directional test against its own null: ``value`` (what its
    #: signature, clear of the conditions' directions, explains of the recording),
    #: ``threshold`` and ``null_var`` (see :func:`_directional_test`); empty where the other
    #: tests found the mismatch, since it is run only where they find none
    directional: dict[str, dict[str, float]] = field(default_factory=dict)
    #: the effect whose directional test alone made the verdict a mismatch, if any
    found_by_direction: str | None = None
    #: per effect, the p-value of an exact test of the recording alone (see
    #: :func:`run_diagnosis`), and the effect whose test alone made the verdict a mismatch
    exact: dict[str, float] = field(default_factory=dict)
    found_by_exact: str | None = None
    heldout: dict[str, dict[float, tuple[float, float]]] = field(default_factory=dict)
    #: per effect fitted but not chosen because its fit stopped at the end of its plausible
    #: range (no estimate), the parameters there
    at_range_end: dict[str, dict[str, float]] = field(default_factory=dict)
    #: whether the greedy addition stopped because such a fit explained more than any
    #: effect that could be chosen
    stopped_at_range_end: bool = False
    #: where a further effect would have been chosen but a secondary parameter a chosen
    #: effect holds (gusts' L_w), freed over its range, explains as much: ``effect``,
    #: ``param``, ``value`` (where the freed fit puts it), ``loss`` (the freed fit's) and
    #: ``further`` (the effect it stood against) with ``further_loss``
    held_explains: dict[str, object] | None = None
    simulations: int = 0
    #: every effect fitted, round by round: ``round``, ``effect``, ``params``, ``loss`` (of
    #: the flight with it), ``heldout_gains`` (per segment left out, the share of its loss
    #: removed), ``bic`` and ``bic_before``, ``change_z`` (the change from its baseline in
    #: its stated uncertainties; null for a first effect that a test of its own found) and
    #: ``outcome``: "chosen", or
    #: why not ("held-out", "bic", "change within its uncertainty", "range end", "another
    #: explains more", "a fit at its range end explains more", "a held parameter explains
    #: as much")
    considered: list[dict[str, object]] = field(default_factory=list)
    #: before each further round, what the model so far leaves, by the detection's three
    #: tests: ``round``, ``loss``, ``top``, ``signature`` (each ``value`` and
    #: ``threshold``), ``beyond_z_flag`` (how many statistics lie beyond z_flag), ``far``
    #: (enough of them) and ``more`` (whether another effect was sought)
    left: list[dict[str, object]] = field(default_factory=list)


class _Stats:
    """z-scores and losses against one ensemble."""

    def __init__(self, base: Ensemble, r: np.ndarray, c: float) -> None:
        self.mu = base.mean
        n = base.values.shape[0]
        floor = 1e-3 * np.abs(self.mu) + 1e-9
        self.sigma = np.sqrt(base.sd**2 * (1 + 1.0 / n) + floor**2)
        self.r = r
        self.c = c

    def weighted_by(self, ens: Ensemble) -> _Stats:
        """The same recording against ``ens``'s spread (where it has one): the weights of
        a fit's second step."""
        w = _Stats(ens, self.r, self.c)
        w.sigma = np.where(np.isfinite(w.sigma) & (w.sigma > 0), w.sigma, self.sigma)
        w.mu = self.mu
        return w

    def z(self, mean: np.ndarray | None = None) -> np.ndarray:
        mu = self.mu if mean is None else mean
        return (self.r - mu) / self.sigma

    def z_of(self, values: np.ndarray) -> np.ndarray:
        """The z-scores of another flight's summaries against the same ensemble."""
        return (values - self.mu) / self.sigma

    def loss(self, mean: np.ndarray | None = None, mask: np.ndarray | None = None) -> float:
        z = self.z(mean)
        h = huber(z, self.c)
        if mask is not None:
            h = h[mask]
        return float(np.nansum(h))


def expected_max(values: Sequence[float], k: int) -> float:
    """The expected largest of ``k`` draws without replacement from ``values`` (their own
    largest where ``k`` is their number or more): an order statistic of a fixed sample
    size, whatever the ensemble's. With x_(1) <= ... <= x_(n), it is
    sum_i x_(i) C(i - 1, k - 1) / C(n, k)."""
    x = np.sort(np.asarray(values, dtype=float))
    n = x.size
    if n == 0:
        raise ValueError("expected_max of no values")
    k = max(1, min(int(k), n))
    w = np.array([math.comb(i, k - 1) for i in range(n)], dtype=float) / math.comb(n, k)
    return float(np.dot(w, x))


def _top_loss(z: np.ndarray, m: int, clip: float) -> float:
    """Sum of the ``m`` largest z^2 (each capped at clip^2): a mismatch in a few statistics."""
    a = np.sort(np.minimum(np.abs(z[np.isfinite(z)]), clip))[::-1][:m]
    return float(np.sum(a * a))


def _null_z(base: Ensemble, c: float) -> list[np.ndarray]:
    """Each member against the others: the z-scores a flight the baseline explains gets."""
    out = []
    n = base.values.shape[0]
    for j in range(n):
        rest = Ensemble(base.settings, base.keys, np.delete(base.values, j, axis=0))
        out.append(_Stats(rest, base.values[j], c).z())
    return out


def _explained(
    z: np.ndarray,
    signatures: Mapping[str, np.ndarray],
    specs: Sequence[EffectSpec],
    c: float,
    boxes: Mapping[str, tuple[float, float]],
) -> dict[str, float]:
    """Per effect, the robust loss its signature removes from ``z`` at the best scale
    (within ``boxes``: each effect's bounds in steps)."""
    m = np.isfinite(z)
    full = float(np.sum(huber(z[m], c)))
    out = {}
    for spec in specs:
        _, loss = _fit_scale(z, signatures[spec.id], c, boxes[spec.id])
        out[spec.id] = full - loss
    return out


def _directional_test(
    z0: np.ndarray,
    null_z: Sequence[np.ndarray],
    s: np.ndarray,
    nuisance: Sequence[np.ndarray],
    box: tuple[float, float],
    c: float,
    t: float,
    min_spread: float = 2.0,
    var_floor: float = 1.0,
) -> dict[str, float]:
    """One effect's directional test: the square of the (capped) z-scores' projection on
    its signature made orthogonal to the conditions' directions ``nuisance`` (only the
    signs ``box`` allows count), against ``t`` times the variance of the same projection
    over the null members (``null_var``), taken as at least ``var_floor``. A signature the
    conditions all but span, or one carried by a single statistic (a participation ratio
    under ``min_spread``), has no test of its own (threshold infinite).

    The floor: each z-score has unit variance against the ensemble by construction, so the
    projection on a unit direction has about that where the statistics are independent. A
    few null members can read far less where the direction rests on a few statistics with
    rare large jumps (a lag that finds a side peak), and the threshold would then fall to
    what one such jump, even capped, exceeds: with it, a direction needs two or more
    statistics at their caps together."""
    m = np.isfinite(s)
    for v in nuisance:
        m &= np.isfinite(v)
    sm = s[m]
    if nuisance:
        N = np.vstack([v[m] for v in nuisance]).T
        sm = sm - N @ np.linalg.lstsq(N, sm, rcond=None)[0]
    norm = float(np.dot(sm, sm))
    # a signature of one statistic (the tether's stiffness moves one lag by a sample) is a
    # test of that statistic, for the top test to judge: the projection inherits its tails,
    # and the effects are too few to correct for the ~500 of them
    spread = norm**2 / float(np.sum(sm**4)) if norm > 0.0 else 0.0
    if norm == 0.0 or norm <= 0.05 * float(np.dot(s[m], s[m])) or spread < min_spread:
        return {"value": 0.0, "threshold": math.inf, "null_var": math.nan}

    def proj(z: np.ndarray) -> float:
        return float(np.dot(sm, np.nan_to_num(np.clip(z[m], -c, c)))) / math.sqrt(norm)

    null_var = float(np.mean([proj(zj) ** 2 for zj in null_z])) if null_z else 0.0
    if not null_var > 0.0:
        return {"value": 0.0, "threshold": math.inf, "null_var": math.nan}
    p0 = proj(z0)
    lo, hi = box
    value = 0.0 if (lo >= 0 and p0 < 0) or (hi <= 0 and p0 > 0) else p0 * p0
    return {"value": value, "threshold": t * max(null_var, var_floor), "null_var": null_var}


def _directional_tests(
    source: SummarySource,
    st: _Stats,
    keys: list[str],
    base_sig: Ensemble,
    sig_seeds: Sequence[int],
    z0: np.ndarray,
    null_z: list[np.ndarray],
    signatures: Mapping[str, np.ndarray],
    specs: Sequence[EffectSpec],
    boxes: Mapping[str, tuple[float, float]],
    cfg: EngineConfig,
) -> tuple[dict[str, dict[str, float]], int]:
    """Every effect's :func:`_directional_test`, and the simulations it took: the conditions'
    directions (a source that draws conditions says how to shift them, with common random
    numbers) and ``cfg.null_extra`` more baseline members for the null (new seeds)."""
    conditions = [(c, sig_seeds) for c in getattr(source, "conditions", [])]
    extra_seeds = [cfg.seed0 + cfg.seeds + i for i in range(cfg.null_extra)]
    extra = [({}, extra_seeds)] if extra_seeds else []
    answers = _summaries_many(source, conditions + extra)
    nuisance = [
        np.nanmean(Ensemble.from_series(c, series, keys).values - base_sig.values, axis=0)
        / st.sigma
        for (c, _), series in zip(conditions, answers[: len(conditions)], strict=True)
    ]
    null = list(null_z) + [
        st.z_of(np.array([s.get(k, np.nan) for k in keys], dtype=float))
        for series in answers[len(conditions) :]
        for s in series
    ]
    t = float(f_dist.isf(cfg.effect_alpha / max(len(specs), 1), 1, len(null)))
    tests = {
        sp.id: _directional_test(
            z0, null, signatures[sp.id], nuisance, boxes[sp.id], cfg.huber_c, t
        )
        for sp in specs
    }
    return tests, sum(len(w) for _, w in conditions + extra)


def _parse_key(key: str) -> tuple[float, str, str, tuple[float, float] | None]:
    seg, channel, stat = key.split("/", 2)
    band = None
    if "[" in stat:
        stat, b = stat[:-1].split("[")
        lo, hi = b.split(",")
        band = (float(lo), float(hi))
    return float(seg.removesuffix("m")), channel, stat, band


def _fit_scale(
    z0: np.ndarray,
    s: np.ndarray,
    c: float,
    bounds: tuple[float, float],
    mask: np.ndarray | None = None,
) -> tuple[float, float]:
    """a minimising sum huber(z0 - a s) within bounds (a in step units); returns (a, loss)."""
    m = np.isfinite(z0) & np.isfinite(s)
    if mask is not None:
        m &= mask
    if not m.any() or not np.any(s[m]):
        return 0.0, float(np.nansum(huber(z0[m], c)))

    zm, sm = z0[m], s[m]

    def f(a: float) -> float:
        return float(np.sum(huber(zm - a * sm, c)))

    # The capped loss is flat where every residual is past the cap, and it can have more
    # than one valley: a grid over the box (with 0 and the least-squares scale) finds the
    # best valley, and Brent's method refines it between the grid's neighbours.
    lo, hi = bounds
    grid = np.linspace(lo, hi, _SCALE_GRID)
    a_ls = float(np.dot(zm, sm) / np.dot(sm, sm))
    grid = np.unique(np.concatenate([grid, np.clip([0.0, a_ls], lo, hi)]))
    losses = np.sum(huber(zm[None, :] - grid[:, None] * sm[None, :], c), axis=1)
    return _refine_on_grid(f, grid, losses, xatol=1e-4)


def _refine_on_grid(
    f: Callable[[float], float], grid: np.ndarray, losses: np.ndarray, xatol: float
) -> tuple[float, float]:
    """The grid's best point, refined by Brent's method between its neighbours."""
    i = int(np.argmin(losses))
    a_lo, a_hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    a, loss = float(grid[i]), float(losses[i])
    if a_hi > a_lo:
        res = minimize_scalar(f, bounds=(a_lo, a_hi), method="bounded", options={"xatol": xatol})
        if res.fun <= loss:
            a, loss = float(res.x), float(res.fun)
    return a, loss


def run_diagnosis(
    recorded: pd.Series,
    source: SummarySource,
    cfg: EngineConfig | None = None,
    progress: Callable[[str, float], None] | None = None,
    baselines: Mapping[str, float] | None = None,
    exact: Mapping[str, float] | None = None,
) -> DiagnosisResult:
    """Diagnose ``recorded`` summaries against the baseline ``source``.

    ``baselines`` overrides an effect's baseline value where the flight sets it (the
    configured shear exponent is the baseline of ``wind_shear``). ``exact`` gives, per
    effect, the p-value of a test of the recording alone whose null distribution is known
    without an ensemble (the segments' mean directions against the vanes' own errors, for
    a wandering direction): where the loss, top and signature tests find no mismatch, one
    below ``effect_alpha`` over the effects is one, that effect is fitted first, and the
    directional test's simulations are not spent.
    """
    cfg = cfg or EngineConfig()
    say = progress or (lambda msg, frac: None)
    seeds = [cfg.seed0 + i for i in range(cfg.seeds)]
    sig_seeds = seeds[: cfg.signature_seeds]
    sims = 0

    def ensemble(settings: Settings, which: Sequence[int]) -> list[pd.Series]:
        nonlocal sims
        sims += len(which)
        return source.summaries(settings, which)

    say("baseline ensemble", 0.0)
    base_series = ensemble({}, seeds)
    keys = [k for k in recorded.index if np.isfinite(recorded[k])]
    base = Ensemble.from_series({}, base_series, keys)
    present = np.mean(np.isfinite(base.values), axis=0) >= 0.75
    keys = [k for k, ok in zip(keys, present, strict=True) if ok]
    base = Ensemble.from_series({}, base_series, keys)
    r = np.array([recorded[k] for k in keys], dtype=float)
    st = _Stats(base, r, cfg.huber_c)
    z0 = st.z()
    loss0 = st.loss()
    null_z = _null_z(base, cfg.huber_c)
    null = [float(np.nansum(huber(zj, cfg.huber_c))) for zj in null_z]
    null_top = [_top_loss(zj, cfg.top_m, cfg.top_clip) for zj in null_z]
    # A flight the baseline explains scatters about the null's median (the whole-flight
    # test); a mismatch confined to a few statistics (a time offset moves only the lags)
    # shows in the largest few z^2 instead, judged against the largest the null shows.
    threshold = cfg.null_factor * float(np.median(null))
    top0 = _top_loss(z0, cfg.top_m, cfg.top_clip)
    top_threshold = cfg.top_factor * expected_max(null_top, cfg.null_max_of)
    flagged = np.abs(z0) > cfg.z_flag
    segments = np.array([source.segment_of(k) for k in keys])
    mismatches = []
    for i in np.argsort(-np.abs(z0)):
        if not flagged[i]:
            break
        seg, ch, stat, band = _parse_key(keys[i])
        mismatches.append(
            Mismatch(seg, ch, stat, band, float(r[i]), float(st.mu[i]), float(z0[i]), keys[i])
        )

    # -- 2. signatures with common random numbers ------------------------------------
    base_sig = Ensemble.from_series({}, base_series[: len(sig_seeds)], keys)
    specs = [EFFECTS[e] for e in cfg.effects]

    def spec_base(spec: EffectSpec) -> float:
        return (baselines or {}).get(spec.id, spec.baseline)

    bounds = {sp.id: sp.bounds(spec_base(sp)) for sp in specs}  # in a, at this flight's baselines
    boxes = {  # the same in steps of a (the signatures' unit), low to high
        sp.id: tuple(sorted(b / sp.step for b in bounds[sp.id])) for sp in specs
    }

    signatures: dict[str, np.ndarray] = {}
    say(f"signatures of {len(specs)} effects", 0.05)
    requests = [({sp.id: sp.params(sp.step, spec_base(sp))}, sig_seeds) for sp in specs]
    sims += sum(len(w) for _, w in requests)
    for spec, (settings, _), series in zip(
        specs, requests, _summaries_many(source, requests), strict=True
    ):
        pert = Ensemble.from_series(settings, series, keys)
        diff = np.nanmean(pert.values - base_sig.values, axis=0)
        signatures[spec.id] = diff / st.sigma  # z per step
    # the directional test: an effect moves many statistics a little, coherently, which the
    # whole loss barely sees; the loss its signature explains is judged against the most
    # any signature explains of a null member
    explained0 = _explained(z0, signatures, specs, cfg.huber_c, boxes)
    null_explained = [
        max(_explained(zj, signatures, specs, cfg.huber_c, boxes).values()) for zj in null_z
    ]
    sig0 = max(explained0.values()) if explained0 else 0.0
    sig_threshold = cfg.signature_factor * expected_max(null_explained, cfg.null_max_of)
    tests = {
        "loss": {"value": loss0, "threshold": threshold},
        "top": {"value": top0, "threshold": top_threshold},
        "signature": {"value": sig0, "threshold": sig_threshold},
    }
    # the loss and top tests also need a few statistics far out (one that jumps is not a
    # mismatch); the directional test needs many that move together, as a signature says
    is_mismatch = (
        (loss0 > threshold or top0 > top_threshold) and int(flagged.sum()) >= cfg.min_flagged
    ) or sig0 > sig_threshold
    # an exact test of the recording alone, at the directional tests' level (as -log10 p):
    # it costs no simulation, so it goes before them
    found_exact = None
    known = [(e, p) for e, p in (exact or {}).items() if any(sp.id == e for sp in specs)]
    if known:
        e, p = min(known, key=lambda kv: kv[1])
        alpha = cfg.effect_alpha / max(len(specs), 1)
        tests["exact"] = {"value": -math.log10(max(p, 1e-300)), "threshold": -math.log10(alpha)}
        if not is_mismatch and p < alpha:
            found_exact, is_mismatch = e, True
    # where none of those finds a mismatch, the directional test effect by effect (see
    # EngineConfig; its simulations are spent only here): the effect that stands out most
    # against its own null is the evidence, and only it is fitted first (another would fit
    # the flight's own sampling error, or the cross-talk of this one's signature)
    directional_tests: dict[str, dict[str, float]] = {}
    directional = None
    if not is_mismatch:
        directional_tests, n_sims = _directional_tests(
            source, st, keys, base_sig, sig_seeds, z0, null_z, signatures, specs, boxes, cfg
        )
        sims += n_sims
        e = max(
            directional_tests,
            key=lambda k: directional_tests[k]["value"] / directional_tests[k]["threshold"],
            default=None,
        )
        if e is not None:
            tests["effect_signature"] = dict(directional_tests[e])
            if directional_tests[e]["value"] > directional_tests[e]["threshold"]:
                directional, is_mismatch = e, True
    result = DiagnosisResult(
        verdict="mismatch" if is_mismatch else "consistent",
        loss=loss0,
        null_losses=null,
        threshold=threshold,
        z=dict(zip(keys, z0.tolist(), strict=True)),
        tests=tests,
        directional=directional_tests,
        found_by_direction=directional,
        exact=dict(exact or {}),
        found_by_exact=found_exact,
        mismatches=mismatches,
        candidates=[],
        chosen=[],
        confounded=[],
        fit={
            "before": loss0,
            "after": loss0,
            "heldout_segment_m": None,
            "heldout_before": None,
            "heldout_after": None,
        },
    )
    cands = []
    for spec in specs:
        a, loss = _fit_scale(z0, signatures[spec.id], cfg.huber_c, boxes[spec.id])
        cands.append(
            Candidate(
                spec.id, (loss0 - loss) / loss0, spec.params(a * spec.step, spec_base(spec)), a
            )
        )
    cands.sort(key=lambda c: -c.score)
    result.candidates = cands
    if not is_mismatch:
        result.simulations = sims
        say("consistent", 1.0)
        return result
    ids = [c.effect for c in cands]
    for i, a_id in enumerate(ids[:4]):
        for b_id in ids[i + 1 : 5]:
            sa, sb = signatures[a_id], signatures[b_id]
            m = np.isfinite(sa) & np.isfinite(sb)
            cos = float(
                np.dot(sa[m], sb[m]) / (np.linalg.norm(sa[m]) * np.linalg.norm(sb[m]) + 1e-30)
            )
            if abs(cos) > 0.7:
                result.confounded.append((a_id, b_id, cos))

    # -- 3. fit, refine, check held out -------------------------------------------------
    seg_values = sorted(set(segments.tolist()))
    chosen: list[tuple[EffectSpec, float, np.ndarray]] = []  # spec, a (coordinate), mean
    current_mean = st.mu.copy()
    current_loss = loss0
    n_stats = len(keys)

    def fitted_settings(extra: list[tuple[EffectSpec, float]]) -> Settings:
        return {sp.id: sp.params(a, spec_base(sp)) for sp, a in extra}

    secants: dict[str, np.ndarray] = {}  # z per unit of a, from the model before the effect
    fits: dict[str, _Fit] = {}
    held_steps: dict[tuple[str, str], np.ndarray] = {}

    def held_step(spec: EffectSpec, name: str) -> np.ndarray:
        """d(summaries)/d ln(held value) of ``spec``'s secondary ``name``, simulated once."""
        if (spec.id, name) not in held_steps:
            held_steps[spec.id, name] = _held_step(
                spec, name, fits[spec.id], ensemble, sig_seeds, keys
            )
        return held_steps[spec.id, name]

    for round_ in range(cfg.max_effects):
        if round_ > 0:
            # what is left, by the same three tests as the detection: within the
            # sim-against-sim null on all of them, there is nothing more to add
            zr = st.z(current_mean)
            left = [sp for sp in specs if all(sp.id != c.id for c, _, _ in chosen)]
            rest = _explained(zr, signatures, left, cfg.huber_c, boxes)
            rest_sig = max(rest.values(), default=0.0)
            rest_top = _top_loss(zr, cfg.top_m, cfg.top_clip)
            n_far = int(np.sum(np.abs(zr) > cfg.z_flag))
            far = n_far >= cfg.min_flagged
            more = (
                far and (current_loss > threshold or rest_top > top_threshold)
            ) or rest_sig > sig_threshold
            result.left.append(
                {
                    "round": round_ + 1,
                    "loss": {"value": current_loss, "threshold": threshold},
                    "top": {"value": rest_top, "threshold": top_threshold},
                    "signature": {"value": rest_sig, "threshold": sig_threshold},
                    "beyond_z_flag": n_far,
                    "far": far,
                    "more": bool(more),
                }
            )
            if not more:
                break
        best = None
        end_loss = math.inf  # the least loss of a fit stopped at its range's end
        # rank what is left against the residual of the model so far
        zc_round = st.z(current_mean)
        ranked = []
        for spec in specs:
            if any(sp.id == spec.id for sp, _, _ in chosen):
                continue
            _, loss_e = _fit_scale(zc_round, signatures[spec.id], cfg.huber_c, boxes[spec.id])
            ranked.append((loss_e, spec))
        ranked.sort(key=lambda t: t[0])
        # fit the best few, and only those that explain a fair share of what the best does
        gain_best = current_loss - ranked[0][0] if ranked else 0.0
        first = directional or found_exact
        if round_ == 0 and first:  # the effect a test of its own found, however little
            ranked = [t for t in ranked if t[1].id == first]
        else:
            ranked = [t for t in ranked if current_loss - t[0] >= cfg.min_relative_gain * gain_best]
        for _, spec in ranked[: cfg.max_candidates_fitted]:
            say(f"fitting {spec.id}", 0.5 + 0.4 * (round_ + 0.5) / cfg.max_effects)
            fit = _refine(
                spec,
                spec_base(spec),
                chosen,
                current_mean,
                st,
                signatures[spec.id],
                cfg,
                ensemble,
                seeds,
                keys,
                fitted_settings,
            )
            if fit is None:
                continue
            a, mean_a = fit.a, fit.mean
            loss_a = st.loss(mean_a)
            # leave one segment out: fit a on the others along the secant, predict held out
            held = {}
            s_secant = (mean_a - current_mean) / st.sigma / (a if a else 1.0)
            for h in seg_values:
                train = segments != h
                test = ~train
                zc = st.z(current_mean)
                lo, hi = bounds[spec.id]
                a_h, _ = _fit_scale(zc, s_secant, cfg.huber_c, (min(lo, hi), max(lo, hi)), train)
                before = float(np.nansum(huber(zc[test], cfg.huber_c)))
                after = float(np.nansum(huber(zc[test] - a_h * s_secant[test], cfg.huber_c)))
                held[h] = (before, after)
            gains = [(b - a_) / b if b > 0 else 0.0 for b, a_ in held.values()]
            # the first effect answers a mismatch the detection found: all but one of the
            # segments left out in turn must be predicted better, and all of them together
            # (a real drag change on another program's flight: 63 %, -4.7 %, 64 %); a
            # further one fits what the first left, where a fudge is likeliest, so every
            # segment must be (added mass beside the demo's gusts: 0.7 %, 22 %, 10 %)
            need = len(gains) if chosen else max(1, len(gains) - 1)
            improves = sum(g > cfg.heldout_min_gain for g in gains) >= need and sum(
                b for b, _ in held.values()
            ) > sum(a_ for _, a_ in held.values())
            # BIC, with the choice among the candidates counted (a Bonferroni-like term)
            k = len(chosen) + 1
            penalty = math.log(n_stats) + 2 * math.log(len(specs))
            bic_new = loss_a + k * penalty
            bic_old = current_loss + (k - 1) * penalty
            result.heldout[spec.id] = held
            # a further effect must also stand out of its own fit's sampling error: its
            # change from the baseline beyond min_further_z stated uncertainties (an
            # intensity ratio of 1.13 +- 0.10 beside a real tether stiffness is not)
            change_z = None
            need_z = cfg.min_further_z if chosen else cfg.min_first_z
            # the first effect too, where only the whole-flight tests found the mismatch
            # (one found by a test of its own, its signature or the vanes', is significant
            # by that test): a flight the baseline explains but another program made fitted
            # a shear of m 0.173 +- 0.061 against the tower's 0.077, 1.6 of them
            if chosen or (need_z > 0 and not first):
                sa = _uncertainty(
                    spec,
                    signatures[spec.id],
                    s_secant,
                    loss_a,
                    n_stats,
                    len(chosen) + 1,
                    null_z,
                    cfg,
                    bounds[spec.id],
                    # as the stated uncertainty has it, less the held parameters' share
                    # (an ensemble more per candidate)
                    fit.scatter(),
                )
                change_z = abs(a) / sa if sa > 0 else math.inf
            at_end = _at_range_end(a, fit.box)
            record = {
                "round": round_ + 1,
                "effect": spec.id,
                "params": spec.params(a, spec_base(spec)),
                "loss": loss_a,
                "heldout_gains": dict(zip(held, gains, strict=True)),
                "bic": bic_new,
                "bic_before": bic_old,
                "change_z": change_z,
                "outcome": (
                    "range end"
                    if at_end
                    else "held-out"
                    if not improves
                    else "change within its uncertainty"
                    if change_z is not None and change_z < need_z
                    else "bic"
                    if bic_new >= bic_old
                    else "candidate"
                ),
            }
            result.considered.append(record)
            if change_z is not None:
                improves = improves and change_z >= need_z
            if at_end:
                # the fit stopped at the end of the effect's plausible range: the data want
                # more of it than it can give, so the value is no estimate and the effect is
                # not chosen (--paper's added mass stopped at C_a 2.5, its upper end)
                result.at_range_end[spec.id] = spec.params(a, spec_base(spec))
                if improves and bic_new < bic_old:
                    end_loss = min(end_loss, loss_a)
                continue
            if improves and bic_new < bic_old and (best is None or loss_a < best[2]):
                best = (spec, a, loss_a, mean_a, held, s_secant, fit)
        this_round = [c for c in result.considered if c["round"] == round_ + 1]
        if best is not None and end_loss < best[2]:
            # what would explain most is beyond every candidate's range: another effect
            # chosen now would fit that with the wrong physics (a toy's added mass at twice
            # its range: the tether's stiffness and two more were chosen in its place)
            result.stopped_at_range_end = True
            for c in this_round:
                if c["outcome"] == "candidate":
                    c["outcome"] = "a fit at its range end explains more"
            break
        if best is None:
            break
        if chosen:
            # a further effect must explain more than the secondary parameters the chosen
            # ones hold could, freed over their plausible ranges (gusts at L_w 15.6 m with
            # 20 held: a lateral gain of 1.09 took up what the held L_w left)
            rival = _held_rival(chosen, fits, held_step, st, current_mean, cfg.huber_c)
            if rival is not None and rival["loss"] <= best[2]:
                result.held_explains = {**rival, "further": best[0].id, "further_loss": best[2]}
                for c in this_round:
                    if c["outcome"] == "candidate":
                        c["outcome"] = "a held parameter explains as much"
                break
        spec, a, loss_a, mean_a, held, s_secant, fit = best
        for c in this_round:
            if c["outcome"] == "candidate":
                c["outcome"] = "chosen" if c["effect"] == spec.id else "another explains more"
        chosen.append((spec, a, mean_a))
        result.at_range_end.pop(spec.id, None)  # beside the others, within its range
        secants[spec.id] = s_secant
        fits[spec.id] = fit
        current_mean, current_loss = mean_a, loss_a
        result.fit.setdefault("heldout_folds", {})[spec.id] = [
            {"segment_m": h, "before": b, "after": a_} for h, (b, a_) in sorted(held.items())
        ]
        if round_ == 0:
            h = max(held)  # the longest tether: the farthest from the others' physics
            result.fit.update(
                {"heldout_segment_m": h, "heldout_before": held[h][0], "heldout_after": held[h][1]}
            )
    result.fit["after"] = current_loss
    for spec, a, _mean in chosen:
        # the secondary parameters the fit holds (gusts' L_w): how far the answer would move
        # over each one's plausible range, by a linearised fit with that parameter free
        held: dict[str, dict[str, tuple[float, float]]] = {}
        held_var = 0.0
        for name in spec.held_range:
            say(f"{spec.id}: {name} held", 0.95)
            var, shifts = _held_parameter(
                spec,
                name,
                fits[spec.id],
                held_step(spec, name),
                current_loss,
                n_stats,
                current_mean,
                cfg.huber_c,
            )
            held_var += var
            held[name] = {
                "range": spec.held_range[name],
                "primary": tuple(
                    spec.value(float(np.clip(a + d, *bounds[spec.id])), spec_base(spec))
                    for d in shifts
                ),
            }
        sa = _uncertainty(
            spec,
            signatures[spec.id],
            secants[spec.id],
            current_loss,
            n_stats,
            len(chosen),
            null_z,
            cfg,
            bounds[spec.id],
            fits[spec.id].scatter(),
        )
        sa = math.sqrt(sa * sa + held_var)
        hi_v = spec.value(a + sa, spec_base(spec))
        lo_v = spec.value(max(a - sa, bounds[spec.id][0]), spec_base(spec))
        result.chosen.append(
            Chosen(
                spec.id,
                spec.params(a, spec_base(spec)),
                {spec.primary: abs(hi_v - lo_v) / 2},
                a,
                held,
            )
        )
    result.z_after = dict(zip(keys, st.z(current_mean).tolist(), strict=True))
    result.simulations = sims
    say("done", 1.0)
    return result


def _uncertainty(
    spec: EffectSpec,
    signature: np.ndarray,
    secant: np.ndarray,
    loss: float,
    n_stats: int,
    n_effects: int,
    null_z: Sequence[np.ndarray],
    cfg: EngineConfig,
    bounds: tuple[float, float],
    at_estimate: float = 0.0,
) -> float:
    """The stated uncertainty of a fitted coordinate a (its units): at least the fit's
    scatter on the baseline's members and ``at_estimate`` (:meth:`_Fit.scatter`)."""
    m = np.isfinite(signature)
    resid = loss / max(n_stats - n_effects, 1)
    sa = math.sqrt(max(resid, 1.0)) / (np.linalg.norm(signature[m]) + 1e-30) * spec.step
    # the curvature's figure treats the statistics as independent, which those the
    # flight's conditions move together (the mean geometry under the 10 m wind's
    # sampling error) are not; the scatter of the same fit on the null's members (a
    # parametric bootstrap: each member drew its own conditions) is the honest figure
    # an effect that adds variance makes the statistics noisier at the estimate than at
    # the baseline (a wandering direction's segment means): the scatter there, too
    return max(sa, _null_scatter(null_z, secant, cfg.huber_c, bounds), at_estimate)


def _held_step(
    spec: EffectSpec,
    name: str,
    fit: _Fit,
    ensemble: Callable[[Settings, Sequence[int]], list[pd.Series]],
    sig_seeds: Sequence[int],
    keys: list[str],
) -> np.ndarray:
    """d(summaries)/dl at ``fit``'s estimate, l = ln(value / held) of ``spec``'s secondary
    ``name``: a step to 1.5 times the held value, common random numbers against the
    estimate's members."""
    _, settings, at = fit.nearest()
    moved = {k: dict(v) for k, v in settings.items()}
    moved[spec.id][name] = spec.secondary[name] * 1.5
    n = len(sig_seeds)
    values = Ensemble.from_series(moved, ensemble(moved, list(sig_seeds)), keys).values
    return np.nanmean(values - at[:n], axis=0) / math.log(1.5)


def _held_rival(
    chosen: Sequence[tuple[EffectSpec, float, np.ndarray]],
    fits: Mapping[str, _Fit],
    held_step: Callable[[EffectSpec, str], np.ndarray],
    st: _Stats,
    mean: np.ndarray,
    c: float,
) -> dict[str, object] | None:
    """The least loss the model so far (summaries ``mean``) reaches with one held secondary
    parameter of a chosen effect freed over its ``held_range`` and that effect's a refitted
    beside it, both linearised at the fit (:func:`_held_step`, the fit's path): ``effect``,
    ``param``, ``value``, ``loss`` of the best such, or None where none holds one. It costs
    a parameter, as a further effect does."""
    best = None
    z0 = st.z(mean)
    for spec, a, _ in chosen:
        fit = fits[spec.id]
        s_a = _path_slope(fit.path, fit.a) / st.sigma
        for name in spec.held_range:
            s_l = held_step(spec, name) / st.sigma
            m = np.isfinite(z0) & np.isfinite(s_l) & np.isfinite(s_a)
            held = spec.secondary[name]
            lo, hi = spec.held_range[name]

            def f(x: np.ndarray, z=z0[m], s_a=s_a[m], s_l=s_l[m]) -> float:
                return float(np.sum(huber(z - x[0] * s_a - x[1] * s_l, c)))

            res = minimize(
                f,
                np.zeros(2),
                method="L-BFGS-B",
                bounds=[
                    (fit.box[0] - a, fit.box[1] - a),
                    (math.log(lo / held), math.log(hi / held)),
                ],
            )
            if best is None or res.fun < best["loss"]:
                best = {
                    "effect": spec.id,
                    "param": name,
                    "value": held * math.exp(float(res.x[1])),
                    "loss": float(res.fun),
                }
    return best


def _held_parameter(
    spec: EffectSpec,
    name: str,
    fit: _Fit,
    step: np.ndarray,
    loss: float,
    n_stats: int,
    mean: np.ndarray,
    c: float,
) -> tuple[float, tuple[float, float]]:
    """What holding ``spec``'s secondary ``name`` does to the fitted coordinate a.

    With l = ln(value / held) the summaries near the estimate are taken as linear in a
    and l: S_a the fit's path there, S_l a step to 1.5 times the held value (common
    random numbers against the estimate's members), both in z. Holding l, the best a
    moves by b = -(S_a . S_l) / (S_a . S_a) per unit of l. l is log-uniform over its
    ``held_range`` (variance ln(hi / lo)^2 / 12) a priori, and what the data say of it
    beside a (the Schur complement S_l . S_l - (S_a . S_l)^2 / (S_a . S_a), over the
    residual variance per statistic) narrows that. a's error from holding l is b times
    l's, whose mean square is the posterior's variance plus the square of its mean (the
    residual at the fitted model's ``mean``, in z capped at ``c``, projected on S_l clear
    of S_a).
    ``step`` is d(summaries)/dl (:func:`_held_step`).
    Returns that (a's units squared) and a's shifts at the range's ends."""
    held = spec.secondary[name]
    lo, hi = spec.held_range[name]
    s_l = step / fit.st.sigma
    s_a = _path_slope(fit.path, fit.a) / fit.st.sigma
    m = np.isfinite(s_l) & np.isfinite(s_a)
    s_l, s_a = s_l[m], s_a[m]
    i_aa = float(s_a @ s_a)
    if i_aa <= 0:
        return 0.0, (0.0, 0.0)
    i_al, i_ll = float(s_a @ s_l), float(s_l @ s_l)
    b = -i_al / i_aa
    resid = max(loss / max(n_stats - 1, 1), 1.0)
    prior = math.log(hi / lo) ** 2 / 12.0
    post = 1.0 / (max(i_ll - i_al * i_al / i_aa, 0.0) / resid + 1.0 / prior)
    # where the residual at the estimate lies along S_l (clear of S_a), l is not where it
    # is held: the posterior mean, whose square the held estimate's error also carries
    r = np.clip(fit.st.z(mean)[m], -c, c)
    s_perp = s_l - (i_al / i_aa) * s_a
    l_hat = post * float(s_perp @ r) / resid
    return b * b * (post + l_hat * l_hat), (b * math.log(lo / held), b * math.log(hi / held))


def _at_range_end(a: float, box: tuple[float, float], tol: float = 0.01) -> bool:
    """Whether ``a`` lies within ``tol`` of the box's width of an end of ``box`` other than
    a = 0 (the baseline, where an effect is off rather than at its limit)."""
    lo, hi = box
    near = tol * (hi - lo)
    return any(end != 0.0 and abs(a - end) <= near for end in (lo, hi))


def _path_slope(path: Sequence[tuple[float, np.ndarray]], a: float) -> np.ndarray:
    """d(summaries)/da of :func:`_path_mean` at ``a`` (the chord it takes there)."""
    (a0, m0), (a1, m1) = _chord(path, a)
    return (m1 - m0) / (a1 - a0)


def _null_scatter(
    null_z: Sequence[np.ndarray], s: np.ndarray, c: float, bounds: tuple[float, float]
) -> float:
    """Standard deviation of the scale fitted along ``s`` to each null member's z-scores:
    the estimate's sampling error where the baseline holds (in the units of ``bounds``)."""
    if len(null_z) < 3:
        return 0.0
    w = abs(bounds[1] - bounds[0])
    a = [_fit_scale(zj, s, c, (-w, w))[0] for zj in null_z]
    return float(np.std(a, ddof=1))


def _refine(
    spec: EffectSpec,
    base_value: float,
    chosen: list[tuple[EffectSpec, float, np.ndarray]],
    current_mean: np.ndarray,
    st: _Stats,
    signature: np.ndarray,
    cfg: EngineConfig,
    ensemble: Callable[[Settings, Sequence[int]], list[pd.Series]],
    seeds: list[int],
    keys: list[str],
    fitted_settings: Callable[[list[tuple[EffectSpec, float]]], Settings],
) -> _Fit | None:
    """Fit the coordinate a of ``spec`` by re-simulating at estimates along the secant."""
    lo, hi = spec.bounds(base_value)
    zc = st.z(current_mean)
    a_step, _ = _fit_scale(
        zc,
        signature,
        cfg.huber_c,
        (lo / spec.step, hi / spec.step) if spec.step > 0 else (hi / spec.step, lo / spec.step),
    )
    a = float(np.clip(a_step * spec.step, lo, hi))
    if abs(a) < 1e-12:
        return None
    prev = [(sp, a_) for sp, a_, _ in chosen]
    # the ensemble means simulated so far, by a: the summaries between (and beyond) them
    # are taken piecewise linearly, so that after the first step the fit follows the
    # chord nearest its answer, not the secant from a = 0 (which, on a response that bends
    # as log band powers do, stops short of the answer)
    path: list[tuple[float, np.ndarray]] = [(0.0, current_mean)]
    box = (min(lo, hi), max(lo, hi))
    st_fit, reweighted = st, False  # the first step's weights: the baseline's spread
    members: dict[float, tuple[Settings, np.ndarray]] = {}  # settings, members
    for i in range(cfg.refine_iterations + cfg.refine_beyond):
        settings = fitted_settings([*prev, (spec, a)])
        ens = Ensemble.from_series(settings, ensemble(settings, seeds), keys)
        members[a] = (settings, ens.values)
        if cfg.two_step_weights and not reweighted:
            # two-step weights, as in two-step GMM: each statistic's spread at the first
            # estimate, where the effect makes some noisier than the baseline's spread says
            # (vertical gusts the quadrature coherency of tension and heave at 0.02-0.1 Hz:
            # weighed by the baseline's spread it held sigma_w 22 % low)
            st_fit, reweighted = st.weighted_by(ens), True
        if all(abs(a - a_) > 1e-9 * max(abs(a), 1.0) for a_, _ in path):
            path.append((a, ens.mean))
        a_new, _ = _fit_path(st_fit, path, box)
        # an answer beyond the simulated points is extrapolated along the nearest chord,
        # which on a response that bends over (a log band power in a noise's variance)
        # stops short of it: there the fit converges only once it lies between simulated
        # points, with up to refine_beyond more ensembles to get there
        simulated = [a_ for a_, _ in path]
        within = min(simulated) - 1e-9 <= a_new <= max(simulated) + 1e-9
        converged = abs(a_new - a) <= 0.1 * abs(a)
        a = a_new
        if abs(a) < 1e-12 or (within and (converged or i + 1 >= cfg.refine_iterations)):
            break
    if abs(a) < 1e-12:
        return None
    return _Fit(a, _path_mean(path, a), path, st_fit, members, box)


@dataclass
class _Fit:
    """One effect's fit: the coordinate ``a``, the summaries there, the simulated
    ``path`` they were taken from, the weights of its last step, and the members of each
    simulated estimate (for the scatter of the fit at the estimate)."""

    a: float
    mean: np.ndarray
    path: list[tuple[float, np.ndarray]]
    st: _Stats
    members: dict[float, tuple[Settings, np.ndarray]]
    box: tuple[float, float]
    _scatter: float | None = field(default=None, init=False, repr=False)

    def nearest(self) -> tuple[float, Settings, np.ndarray]:
        """The simulated estimate nearest ``a``: its a, settings and members' summaries."""
        a_k = min(self.members, key=lambda x: abs(x - self.a))
        return a_k, *self.members[a_k]

    def scatter(self) -> float:
        """Standard deviation of the same fit on each member of the simulated estimate
        nearest ``a``, the path's point there taken without it (a parametric bootstrap at
        the estimate, where an effect that adds variance makes the recording's own
        statistics noisier than the baseline's null says); 0 with fewer than 3 members.
        Computed once: the choice and the stated uncertainty both ask for it."""
        if self._scatter is None:
            self._scatter = self._members_scatter()
        return self._scatter

    def _members_scatter(self) -> float:
        a_k, _, vals = self.nearest()
        n = vals.shape[0]
        if n < 3:
            return 0.0
        out = []
        for j in range(n):
            rest = np.delete(vals, j, axis=0)
            mean_j = np.nanmean(rest, axis=0)
            path_j = [(x, mean_j if x == a_k else m) for x, m in self.path]
            st_j = copy.copy(self.st)
            st_j.r = vals[j]
            out.append(_fit_path(st_j, path_j, self.box)[0])
        return float(np.std(out, ddof=1))


def _path_mean(path: Sequence[tuple[float, np.ndarray]], a: float) -> np.ndarray:
    """The summaries at ``a``, piecewise linearly between the simulated ``path`` points
    (and along the nearest chord beyond them)."""
    if len(path) == 1:
        return path[0][1]
    (a0, m0), (a1, m1) = _chord(path, a)
    return m0 + (m1 - m0) * ((a - a0) / (a1 - a0))


def _chord(
    path: Sequence[tuple[float, np.ndarray]], a: float
) -> tuple[tuple[float, np.ndarray], tuple[float, np.ndarray]]:
    """The two simulated ``path`` points whose chord holds ``a`` (the nearest beyond
    them); the path has at least two."""
    pts = sorted(path, key=lambda p: p[0])
    xs = np.array([p[0] for p in pts])
    j = int(np.clip(np.searchsorted(xs, a) - 1, 0, len(pts) - 2))
    return pts[j], pts[j + 1]


def _fit_path(
    st: _Stats, path: Sequence[tuple[float, np.ndarray]], box: tuple[float, float]
) -> tuple[float, float]:
    """a in ``box`` minimising the robust loss of the summaries along ``path``; (a, loss).

    As :func:`_fit_scale`: a grid over the box (with the simulated points), then Brent's
    method between the best point's neighbours."""
    lo, hi = box

    def f(a: float) -> float:
        return st.loss(_path_mean(path, a))

    grid = np.unique(
        np.concatenate([np.linspace(lo, hi, _SCALE_GRID), np.clip([p[0] for p in path], lo, hi)])
    )
    losses = np.array([f(float(g)) for g in grid])
    return _refine_on_grid(f, grid, losses, xatol=1e-6)
