"""Ensembles of simulated flights configured from a recording, as the diagnosis needs them.

:func:`configure_from_recording` reads what a validation must take from the recorded
flight (wind statistics and profile from its anemometers, tether lengths and durations
from its segments, the aerostat from its metadata) and returns the baseline
configuration, the flight's shape and the sampling uncertainty of the configured
conditions. :class:`SimSummarySource` simulates flights under effect settings (common
random numbers: the seed fixes the turbulence and the nuisance draws), writes each as a
flight file, and reads back the same summary statistics as from the recording.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from contextlib import ExitStack
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from datas.diagnose.summaries import SummaryConfig, flight_summaries
from datas.errors import FlightFormatError, SimulationError
from datas.flight import Flight, gpst_seconds, read_flight
from datas.postproc.analysis import FlightAnalysis
from datas.postproc.wind import WindStats
from datas.sim.config import AerostatParams, Effects, SimConfig, WindParams
from datas.sim.effect_names import effects_from_page_params
from datas.sim.environment import L_u_esdu, S_u, U_mean
from datas.sim.output import FlightSpec, flight_in_memory, simulate_flight

__all__ = [
    "CONDITIONS",
    "Nuisance",
    "stationary_errors",
    "intensity_estimate_ratio",
    "pooled_intensity",
    "RECORD_PERIOD_FACTOR",
    "configure_from_recording",
    "effects_from_settings",
    "SimSummarySource",
    "simulate_summaries",
    "member_flight",
]


def effects_from_settings(settings: dict[str, dict[str, float]]) -> Effects:
    """Effects from ``{effect id: {page parameter: value}}`` (the page's names and units)."""
    return effects_from_page_params(settings)


def stationary_errors(
    U_ref: float,
    I: float,
    m: float,
    heights_m: Sequence[float],
    durations_s: Sequence[float],
    reference_height_m: float = 10.0,
) -> tuple[float, float, float]:
    """Sampling errors of the tower's U10 (relative) and m, and their correlation, for a
    stationary wind: the page's u' at each height (its own realisation, sigma_u = I U_ref,
    L_u(h), U(h)) over segments of ``durations_s``, each independent.

    A record of length T has a mean of variance ``int S_u(f) sinc^2(f T) df`` (about
    ``S_u(0) / 2T``); U10 is the reference anemometer's mean (brought to 10 m with the fitted
    m), m the log-log fit over the heights, so a reading high at 10 m steepens the fit. For
    Flight 9 (3, 5, 10 m): 3.9 % and 0.046 for 3 x 5 min, 2.8 % and 0.033 for 3 x 10 min,
    correlated 0.74 (the notes: "about 3 %" and "+-0.03" over 30 minutes).
    """
    T = np.array([max(float(d), 30.0) for d in durations_s] or [1800.0])
    hs = sorted({float(h) for h in heights_m}) or [10.0]
    f = np.arange(int(4000 * T.max() / T.min()) + 1) * (0.05 / T.max())  # 0 .. 200 / T
    var = []
    for h in hs:
        U_h = max(float(U_mean(h, U_ref, m)), 0.1)
        S = S_u(f, I * U_ref, L_u_esdu(h), U_h)
        v_k = [np.trapezoid(S * np.sinc(f * t) ** 2, f) for t in T]  # each segment's mean
        var.append(float(np.sum(T**2 * np.array(v_k)) / T.sum() ** 2) / U_h**2)
    e_var = np.array(var)
    i_ref = int(np.argmin([abs(h - reference_height_m) for h in hs]))
    if len(hs) < 2:
        return float(np.sqrt(e_var[i_ref])), 0.05, 0.0  # m not fitted: its default, loosely
    x = np.log(np.array(hs) / 10.0)
    w_m = (x - x.mean()) / np.sum((x - x.mean()) ** 2)  # m = w_m . ln(mean_h) + c
    w_U = np.eye(len(hs))[i_ref] + np.log(10.0 / hs[i_ref]) * w_m  # ln U10
    sd_U = float(np.sqrt(np.sum(w_U**2 * e_var)))
    sd_m = float(np.sqrt(np.sum(w_m**2 * e_var)))
    return sd_U, sd_m, float(np.sum(w_U * w_m * e_var) / (sd_U * sd_m))


@dataclass(frozen=True)
class Nuisance:
    """Standard deviations of the configured conditions' sampling errors.

    The conditions a validation configures from a recording are estimates (diagnosis-notes.md:
    over 30 minutes m scatters by about +-0.03 and U10 by about 3 %). How much depends on
    the synthesis, which the page leaves open. Measured under this simulator (periodic on
    each record, as the page's independent implementation evidently is; 24 Flight 9 flights
    of three segments, 120 s spin-up):

    ==============  =========  =======  =======
    recorded        sd U10     sd m     sd I
    ==============  =========  =======  =======
    3 x 3 min       2.95 %     0.027    6.2 %
    3 x 5 min       2.25 %     0.021    4.4 %
    3 x 10 min      1.30 %     0.013    3.3 %
    ==============  =========  =======  =======

    A synthesis with a longer period (the page allows one) gives the record means of a
    stationary process, up to twice these (:func:`stationary_errors`; another program's
    3 x 5 min flights: m 0.035, U10 2.4 %, against 0.017 and 1.2 % here, 10 flights each).
    :meth:`for_recording` takes for U10 and m the larger of these figures widened by 25 %
    and 3/4 of the stationary ones (what a period of two records keeps), correlated as the
    fit makes them; for I from one anemometer the figure measured here, widened by 25 %.
    Each ensemble member draws its conditions from these (the same draw for the same seed).

    I from several anemometers (:func:`pooled_intensity`) scatters about half as much:
    0.016 r^0.52 here and 0.023 r^0.52 in another program's flights (r = 1800 s over the
    recorded time; 3 x 5 and 3 x 7.5 min, 22 flights each); the latter widened by 10 %
    (0.025, more than this simulator's widened by 25 %) is taken.
    """

    U_ref_rel: float
    m: float
    I_rel: float
    corr_U_m: float = 0.0

    @classmethod
    def for_recording(
        cls,
        U_ref: float,
        I: float,
        m: float,
        heights_m: Sequence[float],
        durations_s: Sequence[float],
        reference_height_m: float = 10.0,
        margin: float = 1.25,
        stationary_share: float = 0.75,
        pooled_I: bool = False,
    ) -> Nuisance:
        """The sampling errors of U10, m and I estimated from ``heights_m`` over stretches
        of ``durations_s`` under the page's wind (U_ref, I, m); ``pooled_I``: I is the
        :func:`pooled_intensity` of several anemometers, not the 10 m one's."""
        r = 1800.0 / max(float(sum(durations_s)), 60.0)
        sd_U, sd_m, corr = stationary_errors(
            U_ref, I, m, heights_m, durations_s, reference_height_m
        )
        return cls(
            U_ref_rel=max(margin * 0.013 * r**0.68, stationary_share * sd_U),
            m=max(margin * 0.0127 * r**0.62, stationary_share * sd_m),
            I_rel=(0.025 if pooled_I else margin * 0.033) * r**0.52,
            corr_U_m=corr,
        )

    @classmethod
    def for_duration(cls, seconds: float) -> Nuisance:
        """Flight 9's conditions (4.55 m/s, I 0.22, m 0.11) over three equal segments."""
        return cls.for_recording(4.55, 0.22, 0.11, (3.0, 5.0, 10.0), [seconds / 3.0] * 3)


def intensity_estimate_ratio(seconds: float) -> float:
    """Mean of the measured over the true intensity for ``seconds`` of recorded segments.

    The flight's intensity (the 10 m anemometer's sd over its mean) reads low on short
    records, which lack the spectrum's lowest band: measured under the baseline page (as for
    :class:`Nuisance`), 0.930 for 3 x 3 min, 0.951 for 3 x 5 min, 0.964 for 3 x 10 min,
    i.e. 1 - 0.036 (1800 s / T)^0.55. The configured intensity is the measured one over
    this ratio, so that the ensemble is as turbulent as the flight was.
    """
    return 1.0 - 0.036 * (1800.0 / max(seconds, 60.0)) ** 0.55


def _pooled_sds(wind: WindStats) -> dict[float, float]:
    """The anemometers' speed sds :func:`pooled_intensity` pools: {} unless two or more."""
    sig = {h: s for h, s in wind.sigma_speed_by_height.items() if s > 0 and h > 0}
    return sig if len(sig) >= 2 and wind.u10_mps > 0 else {}


def pooled_intensity(wind: WindStats, recorded_s: float) -> float:
    """The turbulence intensity sigma_u / U10 from every anemometer, corrected for short records.

    Under the page every anemometer sees its own u' of the same sigma_u = I U_ref (with L_u
    and U of its height), so each height's speed sd estimates sigma_u, independently; the 10 m
    one alone (the paper's I) scatters about twice as much as the pooled figure (3 x 7.5 min:
    3.3 % against 1.8 % under this simulator, 5.5 % against 2.7 % in another program's
    flights, 22 flights each). Each height's sd is corrected by :func:`intensity_estimate_ratio`
    for its record in units of its own time scale L_u(h) / U(h), which goes as h^(0.35 - m)
    (a lower anemometer sees more of its scales), and the heights are pooled in log with weights
    proportional to the number of time scales each record holds. With one anemometer, the
    reference one's intensity, corrected so.
    """
    sig = _pooled_sds(wind)
    if not sig:  # the paper's I, from the reference anemometer
        return wind.intensity / intensity_estimate_ratio(recorded_s)
    m = wind.shear_exponent if wind.shear_exponent is not None else 0.11

    def tau(h: float) -> float:  # the page's time scale L_u(h) / U(h), s
        return L_u_esdu(h) / float(U_mean(h, wind.u10_mps, m))

    w = {h: tau(10.0) / tau(h) for h in sig}
    ln_sigma = sum(
        w[h] * np.log(s / intensity_estimate_ratio(recorded_s * w[h])) for h, s in sig.items()
    ) / sum(w.values())
    return float(np.exp(ln_sigma)) / wind.u10_mps


#: The period of the members' wind series over their segment (WindParams.period_factor).
#: A recording is a window of a longer process: its means and slowest wander scatter as a
#: stationary wind's, not as a series periodic on the record (this simulator's default, and
#: evidently the page's independent implementation's). Another program's flights made so
#: (a period of two records) scatter across seeds 1.7-3 times the page's table at 30 m
#: (x 0.75 m against 0.41, sigma_x 0.50 against 0.16, T 3.0 N against 1.8; 16 seeds) and
#: their y means 0.035-0.04 rad of blow-down against 0.016 in periodic members: against
#: periodic members a flight of theirs the baseline explains had 10 statistics beyond 3 sd
#: (of about 200), against members of this period 1.
RECORD_PERIOD_FACTOR = 2.0


def configure_from_recording(
    a: FlightAnalysis, period_factor: float = RECORD_PERIOD_FACTOR
) -> tuple[SimConfig, FlightSpec, Nuisance]:
    """The baseline configuration and flight shape a recording implies; its members' wind
    series repeat after ``period_factor`` times their segment (:data:`RECORD_PERIOD_FACTOR`)."""
    if a.wind is None:
        raise FlightFormatError(
            f"{a.path}: no anemometer data: the simulation cannot be configured from it"
        )
    if not a.segments:
        raise FlightFormatError(f"{a.path}: no segment of constant tether length to simulate")
    m = a.wind.shear_exponent if a.wind.shear_exponent is not None else 0.11
    recorded_s = float(sum(s.duration_s for s in a.segments))
    wind = WindParams(
        U_ref=a.wind.u10_mps,
        I=pooled_intensity(a.wind, recorded_s),
        m=max(m, 0.0),
        direction_deg=a.wind.direction_deg if a.wind.direction_deg is not None else 0.0,
        period_factor=period_factor,
    )
    ref_topic = f"/wind/{a.wind.reference_height_m:g}m/speed"
    flight = read_flight(a.path, topics=["/events", ref_topic])
    aero = flight.aerostat
    aerostat = AerostatParams()
    if aero is not None:
        aerostat = replace(
            aerostat,
            D=aero.diameter_m,
            V=aero.volume_m3,
            F_L=aero.net_lift_n,
            r_Tz=aero.extra.get("confluence_from_cg_m", aerostat.r_Tz),
            r_Bz=aero.extra.get("buoyancy_and_pressure_centre_from_cg_m", aerostat.r_Bz),
        )
    site = flight.site
    if site is not None:
        aerostat = replace(aerostat, r_Az=site.antenna_to_cg_m)
    cfg = SimConfig(aerostat=aerostat, wind=wind)
    lengths = tuple(s.tether_length_m for s in a.segments)
    durations = tuple(round(s.duration_s, 1) for s in a.segments)
    spec = FlightSpec(
        lengths_m=lengths, segment_s=durations, name="ensemble member", truth_rate_hz=0.0
    )
    heights = list(a.wind.mean_speed_by_height) or [10.0]
    blocks = _record_blocks(flight, ref_topic) or list(durations)
    nuisance = Nuisance.for_recording(
        wind.U_ref,
        wind.I,
        wind.m,
        heights,
        blocks,
        a.wind.reference_height_m,
        pooled_I=bool(_pooled_sds(a.wind)),
    )
    return cfg, spec, nuisance


def _record_blocks(flight: Flight, topic: str, gap_s: float = 5.0) -> list[float]:
    """Durations (s) of the contiguous stretches of ``topic``'s samples: the anemometers'
    estimates average over all of them (a tower that ran between segments knows more)."""
    if topic not in flight:
        return []
    t = np.sort(gpst_seconds(flight.topics[topic]))
    if t.size < 2:
        return []
    dt = float(np.median(np.diff(t)))
    cut = np.flatnonzero(np.diff(t) > gap_s) + 1
    return [float(b[-1] - b[0] + dt) for b in np.split(t, cut) if b.size >= 2]


#: The settings key of a shift of the member's conditions, in standard deviations of
#: their sampling errors (``{"U_ref": 1.0}``: U10 one sd high): not an effect of the page,
#: the engine's nuisance directions (see :attr:`SimSummarySource.conditions`).
CONDITIONS = "conditions"


def _member_config(
    cfg: SimConfig, nuisance: Nuisance | None, seed: int, shift: dict[str, float] | None = None
) -> SimConfig:
    """The member's conditions: the configured ones plus its nuisance draw (fixed by seed),
    shifted by ``shift`` standard deviations (keys ``U_ref``, ``m``, ``I``)."""
    if nuisance is None:
        return cfg
    g = np.random.default_rng(np.random.SeedSequence([seed, 424242]))
    dU, dm, dI = g.standard_normal(3)
    rho = nuisance.corr_U_m
    dm = rho * dU + np.sqrt(max(1.0 - rho * rho, 0.0)) * dm
    shift = shift or {}
    dU, dm, dI = dU + shift.get("U_ref", 0.0), dm + shift.get("m", 0.0), dI + shift.get("I", 0.0)
    w = cfg.wind
    wind = replace(
        w,
        U_ref=max(w.U_ref * (1 + nuisance.U_ref_rel * dU), 0.1),
        m=max(w.m + nuisance.m * dm, 0.0),
        I=max(w.I * (1 + nuisance.I_rel * dI), 0.0),
    )
    return replace(cfg, wind=wind)


def member_flight(
    cfg: SimConfig,
    spec: FlightSpec,
    settings: dict[str, dict[str, float]],
    seed: int,
    nuisance: Nuisance | None,
) -> Flight:
    """One ensemble member as a recording: simulated, and as its flight file would read.

    The member is built in memory exactly as :func:`~datas.flight.read_flight` would read
    it from its file (:func:`~datas.sim.output.flight_in_memory`), so that its path through
    the analysis is that of a recorded flight, without writing and reading the file (15 % of
    a member's time). ``wind_shear``'s exponent is relative to the member's configured one.
    """
    settings = dict(settings)
    member = _member_config(cfg, nuisance, seed, settings.pop(CONDITIONS, None))
    eff = effects_from_settings(settings)
    if eff.wind_shear_m is not None:
        eff = replace(eff, wind_shear_m=max(eff.wind_shear_m + member.wind.m - cfg.wind.m, 0.0))
    flight = simulate_flight(replace(member, effects=eff), spec, seed)
    return flight_in_memory(flight, truth=False, name=f"<ensemble member, seed {seed}>")


def simulate_summaries(
    cfg: SimConfig,
    spec: FlightSpec,
    settings: dict[str, dict[str, float]],
    seed: int,
    nuisance: Nuisance | None,
    summary_cfg: SummaryConfig,
) -> pd.Series:
    """One ensemble member's summary statistics (key -> value)."""
    s = flight_summaries(member_flight(cfg, spec, settings, seed, nuisance), summary_cfg)
    return pd.Series(s["value"].to_numpy(), index=s["key"].to_numpy())


def _settings_text(settings: dict[str, dict[str, float]]) -> str:
    """Effect settings in a line: ``added_mass C_a=2.5, ...``, or ``baseline``."""
    parts = [
        f"{eid} " + " ".join(f"{k}={v:.4g}" for k, v in params.items())
        for eid, params in settings.items()
    ]
    return ", ".join(parts) or "baseline"


class SimSummarySource:
    """A :class:`datas.diagnose.engine.SummarySource` backed by the simulator.

    ``executor`` runs the members; without one, :func:`datas.ensemble.make_executor`
    makes one from ``workers`` and ``cluster`` (a process pool ``workers`` wide by default,
    a Dask cluster for ``cluster``) and closes it with the source. The results do not
    depend on which runs them.
    """

    def __init__(
        self,
        cfg: SimConfig,
        spec: FlightSpec,
        nuisance: Nuisance | None,
        summary_cfg: SummaryConfig | None = None,
        workers: int = 2,
        executor: Executor | None = None,
        on_member: Callable[[], None] | None = None,
        cluster: str | None = None,
    ) -> None:
        from datas.ensemble import make_executor, resolve_cluster

        self.cfg, self.spec, self.nuisance = cfg, spec, nuisance
        self.summary_cfg = summary_cfg or SummaryConfig()
        self._stack = ExitStack()
        if executor is None and (workers > 1 or resolve_cluster(cluster) is not None):
            executor = self._stack.enter_context(make_executor(workers, cluster))
        self.executor = executor
        self.on_member = on_member
        self.members = 0
        self.failed: list[str] = []  # why each member that failed did

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> SimSummarySource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summaries(
        self, settings: dict[str, dict[str, float]], seeds: Sequence[int]
    ) -> list[pd.Series]:
        """One Series of summaries per seed, at ``settings``."""
        return self.summaries_many([(settings, seeds)])[0]

    def summaries_many(
        self, requests: Sequence[tuple[dict[str, dict[str, float]], Sequence[int]]]
    ) -> list[list[pd.Series]]:
        """:meth:`summaries` of several settings, all members submitted at once (so that
        the workers stay busy across settings that have fewer members than workers)."""
        args = [
            (self.cfg, self.spec, settings, s, self.nuisance, self.summary_cfg)
            for settings, seeds in requests
            for s in seeds
        ]
        flat: list[pd.Series] = []
        if self.executor is None:
            for a in args:
                flat.append(self._member(lambda a=a: simulate_summaries(*a), a[2], a[3]))
        else:
            futures = [self.executor.submit(simulate_summaries, *a) for a in args]
            for f, a in zip(futures, args, strict=True):
                flat.append(self._member(f.result, a[2], a[3]))
        out, i = [], 0
        for settings, seeds in requests:
            ens = flat[i : i + len(seeds)]
            i += len(seeds)
            # a member the integrator cannot follow is left out (its summaries all
            # missing); an ensemble that loses more than a quarter is not one
            lost = sum(s.empty for s in ens)
            if 4 * lost > len(ens):
                raise SimulationError(
                    f"{lost} of {len(ens)} simulated flights failed at "
                    f"{_settings_text(settings)}: "
                    f"{self.failed[-1] if self.failed else 'no summaries'}"
                )
            out.append(ens)
        return out

    def _member(
        self, run: Callable[[], pd.Series], settings: dict[str, dict[str, float]], seed: int
    ) -> pd.Series:
        """One member's summaries, or an empty Series where its simulation failed (the
        reason, after the member's seed and settings, kept in ``failed``)."""
        try:
            return run()
        except SimulationError as e:
            self.failed.append(f"seed {seed} at {_settings_text(settings)}: {e}")
            return pd.Series(dtype=float)
        finally:
            self._tick()

    def _tick(self) -> None:
        self.members += 1
        if self.on_member is not None:
            self.on_member()

    @property
    def conditions(self) -> list[dict[str, dict[str, float]]]:
        """Settings that shift each configured condition (U10, m, I) by one standard
        deviation of its sampling error: the directions in which the members' own draws
        scatter the statistics (none when the members draw no conditions)."""
        if self.nuisance is None:
            return []
        return [{CONDITIONS: {k: 1.0}} for k in ("U_ref", "m", "I")]

    @staticmethod
    def segment_of(key: str) -> float:
        return float(key.split("/", 1)[0].removesuffix("m"))
