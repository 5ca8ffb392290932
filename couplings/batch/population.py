r"""Population bounce risk: G_crit over sampled pilots (or parameter draws), P(bounce | G) with confidence intervals.

Two kinds of population
-----------------------
* **Pilots** (``kind = "pilots"``): subjects drawn from an anthropometric
  survey (:func:`sample_subjects`; stature and mass by sex), each turned into
  a pilot model by a *subject-scaled pilot factory* ``subject -> LinearModel``
  registered with :func:`register_subject_pilot`.  The project registers
  ``upper-body`` (:func:`upper_body_factory`: the whole-upper-body pilot of
  issue 16, :func:`couplings.analysis.limbs_pilot.upper_body_pilot_linear`).
  ANSUR II samples carry no age; age changes nothing in that model
  (``fmu_src.body.scaling``, "Age and gender"), so the factory gives every
  subject the reference subject's 34 y (:data:`UPPER_BODY_AGE_YEARS`).
  Subjects outside the model's validity (BMI 16.59-36.96, stature
  1.40-2.10 m, mass 40-150 kg) are failed members with the reason.
* **2-DoF pilots** (``kind = "pilots"``, ``--pilot 2dof``, the default
  ``draw="subjects"``): the same subjects, each turned into a 2-DoF pilot by
  :func:`two_dof_subject_table`: the seed fit's arm/hand mass ``m_B`` and
  torso mass ``m_D`` scaled with the subject's left-arm and trunk masses
  from the segment-mass regressions of :mod:`fmu_src.body.scaling`
  (Zanoni et al. 2020, Appendix, eqs. 5-7), every other parameter the seed
  fit's.  Method and limits: ``docs/sweeps.md``, section 4.
* **Parameter uncertainty** (``kind = "parameter uncertainty"``,
  ``draw="fit-covariance"``): draws of the 2-DoF model's identified body
  parameters from their estimated covariance (:func:`parameter_draws`,
  identification of a B2P FRF with :func:`couplings.identify.identify_frf`).
  That is the *estimation uncertainty of one fit*, not pilot-to-pilot
  spread, and every output says so.

Anthropometry: ANSUR II
-----------------------
Gordon et al. 2014, *2012 Anthropometric Survey of U.S. Army Personnel:
Methods and Summary Statistics*, NATICK/TR-15/007 (public working database
ANSUR_II_MALE/FEMALE_Public.csv, Penn State OPEN Design Lab): 4082 men and
1986 women, US Army personnel aged 17-58.  The summary numbers used here
(:data:`ANSUR_II`) are statistics of those public files as tabulated in the
``data/ansur2_summary.json`` of the GitHub repository Nil4s/kine (commit
0b3316505f1b301d283ba64a693ebec828d445ac, "computed by tools/ansur_stats.py");
the stature means agree with a second independent tabulation
(1756.2 / 1628.5 mm).  They were not recomputed from the CSVs here.

Sampling model (per sex): stature S and mass M jointly log-normal,
``ln S ~ N(mu_S, s_S)`` with ``s_S^2 = ln(1 + (sd_S/mean_S)^2)`` and
``mu_S = ln mean_S - s_S^2/2`` (reproduces the survey mean and SD), and
``ln M = mu_M + b (ln S - mu_S) + e``, ``e ~ N(0, s_e)``, where ``b`` is the
survey's least-squares slope of ln mass on ln stature, ``s_lnM`` its SD of
ln mass, ``s_e^2 = s_lnM^2 - b^2 s_S^2`` and ``mu_M = ln mean_M - s_lnM^2/2``.
The implied stature-mass correlation of the logs is ``b s_S / s_lnM``
(0.47 men, 0.54 women).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from .two_dof_population import TWO_DOF_DRAWS, MarkedMarginsTask, format_quantiles, two_dof_subject_table

__all__ = ["SexStatistics", "Survey", "ANSUR_II", "Subject", "sample_subjects", "register_subject_pilot",
           "SUBJECT_PILOT_FACTORIES", "ParameterDraws", "parameter_draws", "RiskSummary", "risk_summary",
           "bounce_probability", "two_dof_subject_table", "TWO_DOF_DRAWS", "format_quantiles"]



@dataclass(frozen=True)
class SexStatistics:
    """Summary statistics of one sex in a survey (SI units)."""

    n: int
    stature_mean_m: float
    stature_sd_m: float
    mass_mean_kg: float
    mass_sd_kg: float
    ln_mass_sd: float
    slope_ln_mass_on_ln_stature: float

    def __post_init__(self):
        for name in ("stature_mean_m", "stature_sd_m", "mass_mean_kg", "mass_sd_kg", "ln_mass_sd"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        s = math.sqrt(math.log1p((self.stature_sd_m / self.stature_mean_m) ** 2))
        if (self.slope_ln_mass_on_ln_stature * s) ** 2 >= self.ln_mass_sd ** 2:
            raise ValueError("slope_ln_mass_on_ln_stature is inconsistent with the SDs (correlation >= 1)")

    @property
    def ln_stature_sd(self) -> float:
        return math.sqrt(math.log1p((self.stature_sd_m / self.stature_mean_m) ** 2))

    @property
    def correlation(self) -> float:
        """Correlation of ln stature and ln mass implied by the slope."""
        return self.slope_ln_mass_on_ln_stature * self.ln_stature_sd / self.ln_mass_sd


@dataclass(frozen=True)
class Survey:
    name: str
    source: str
    population: str
    age_range_years: Tuple[int, int]
    groups: Mapping[str, SexStatistics]

    @property
    def female_fraction(self) -> float:
        return self.groups["female"].n / (self.groups["female"].n + self.groups["male"].n)


ANSUR_II = Survey(
    name="ANSUR II (2012)",
    source=("Gordon C.C., Blackwell C.L., Bradtmiller B. et al., 2012 Anthropometric Survey of U.S. Army "
            "Personnel: Methods and Summary Statistics, NATICK/TR-15/007, U.S. Army NSRDEC, 2014; statistics of the "
            "public working database (ANSUR_II_MALE/FEMALE_Public.csv, openlab.psu.edu/ansur2) as tabulated in "
            "github.com/Nil4s/kine data/ansur2_summary.json @0b33165 (stature, weightkg/10, SD of ln mass, OLS "
            "slope of ln mass on ln stature); not recomputed here"),
    population="U.S. Army personnel (active duty, National Guard, Reserve), 4082 men and 1986 women",
    age_range_years=(17, 58),
    groups={
        "male": SexStatistics(n=4082, stature_mean_m=1.75621, stature_sd_m=0.0685508, mass_mean_kg=85.524,
                              mass_sd_kg=14.2207, ln_mass_sd=0.165394, slope_ln_mass_on_ln_stature=1.99872),
        "female": SexStatistics(n=1986, stature_mean_m=1.62847, stature_sd_m=0.0641995, mass_mean_kg=67.7582,
                                mass_sd_kg=10.9846, ln_mass_sd=0.160474, slope_ln_mass_on_ln_stature=2.19231),
    })


@dataclass(frozen=True)
class Subject:
    """One sampled subject: ``sex`` 'male'/'female', stature (m), mass (kg)."""

    id: int
    sex: str
    stature_m: float
    mass_kg: float


def sample_subjects(n: int, seed: int = 0, female_fraction: Optional[float] = None,
                    survey: Survey = ANSUR_II) -> Dict[str, np.ndarray]:
    """Draw ``n`` subjects: arrays ``id``, ``female`` (bool), ``stature_m``, ``mass_kg`` (see module docstring).

    ``female_fraction`` defaults to the survey's own share (1986/6068 = 0.327 for ANSUR II).
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"number of subjects must be an integer >= 1, got {n!r}")
    ff = survey.female_fraction if female_fraction is None else float(female_fraction)
    if not 0.0 <= ff <= 1.0:
        raise ValueError(f"female fraction must be in [0, 1], got {ff}")
    rng = np.random.default_rng(seed)
    female = rng.random(n) < ff
    z = rng.standard_normal((n, 2))
    stature = np.empty(n)
    mass = np.empty(n)
    for sex, mask in (("female", female), ("male", ~female)):
        g = survey.groups[sex]
        s_s = g.ln_stature_sd
        mu_s = math.log(g.stature_mean_m) - 0.5 * s_s ** 2
        mu_m = math.log(g.mass_mean_kg) - 0.5 * g.ln_mass_sd ** 2
        b = g.slope_ln_mass_on_ln_stature
        s_e = math.sqrt(g.ln_mass_sd ** 2 - (b * s_s) ** 2)
        ln_s = mu_s + s_s * z[mask, 0]
        stature[mask] = np.exp(ln_s)
        mass[mask] = np.exp(mu_m + b * (ln_s - mu_s) + s_e * z[mask, 1])
    return {"id": np.arange(n), "female": female, "stature_m": stature, "mass_kg": mass}


#: name -> factory(subject) -> couplings.analysis.linear.LinearModel of that subject's pilot.
SUBJECT_PILOT_FACTORIES: Dict[str, Callable[[Subject], object]] = {}


def register_subject_pilot(name: str, factory: Callable[[Subject], object]) -> None:
    """Make a subject-scaled pilot model available to populations (``--pilot NAME``).

    The factory gets a :class:`Subject` and returns the subject's linear pilot
    (a :class:`couplings.analysis.linear.LinearModel` with input ``floor_accel_z`` and
    output ``collective_delta``).  Register at import time of the module that
    defines it, so Dask workers that import it see it too.  A factory with the
    attribute ``takes_settings = True`` also takes ``settings=`` (the upper-body
    ``PilotSettings`` of ``--collective-setting`` / ``--recline``); others refuse them.
    """
    if not callable(factory):
        raise TypeError("factory must be callable: subject -> LinearModel")
    SUBJECT_PILOT_FACTORIES[name] = factory


def subject_factory(name: str):
    try:
        return SUBJECT_PILOT_FACTORIES[name]
    except KeyError:
        have = ", ".join(sorted(SUBJECT_PILOT_FACTORIES)) or "none yet"
        raise ValueError(f"no subject-scaled pilot model '{name}' (registered: {have}). Use --pilot 2dof for "
                         f"2-DoF pilots of sampled subjects (--draw fit-covariance: the parameter uncertainty of "
                         f"one fit), or --subjects-only to write the sampled subjects") from None


#: Age (years) given to the sampled subjects of the upper-body factory: ANSUR II samples have no age and
#: age does not enter the upper-body model (validated and recorded only, fmu_src.body.scaling).
UPPER_BODY_AGE_YEARS = 34.0


def upper_body_factory(subject: Subject, warm=None, settings=None):
    """Whole-upper-body pilot (issue 16) of a sampled subject, as a LinearModel (module level: pickles).

    ``warm``: a :class:`fmu_src.body.compiled.WarmStart` carried from the previous (neighbouring)
    subject; :class:`SubjectTask` passes one per chunk, subjects sorted by sex, stature and mass.
    ``settings``: the :class:`~fmu_src.limbs.upper_body_pilot.PilotSettings` of ``--collective-setting``
    and ``--recline`` (:func:`couplings.analysis.limbs_pilot.upper_body_settings`; None = 50 %, 10 deg).
    """
    from couplings.analysis.limbs_pilot import upper_body_pilot_linear
    from fmu_src.body import Subject as BodySubject
    return upper_body_pilot_linear(BodySubject(age=UPPER_BODY_AGE_YEARS, gender=subject.sex,
                                               stature=float(subject.stature_m), mass=float(subject.mass_kg)),
                                   settings, warm=warm, explain_reach=False)


#: Factories that take a ``warm=`` Newton start carried between neighbouring subjects.
upper_body_factory.takes_warm_start = True
#: Factories that take ``settings=`` (collective setting and recline of the upper-body pilot).
upper_body_factory.takes_settings = True


def settings_record(settings=None) -> Dict[str, float]:
    """Collective setting (% of lever travel) and backrest recline (deg) of upper-body ``settings``
    (None = the defaults), as recorded in the outputs of populations and sensitivity studies."""
    from fmu_src.limbs.upper_body_pilot import PilotSettings
    st = settings if settings is not None else PilotSettings()
    return {"pilot_collective_setting_percent": 100.0 * st.collective_setting,
            "pilot_recline_deg": float(st.options.posture.recline_deg)}


register_subject_pilot("upper-body", upper_body_factory)


#: Subjects are drawn in blocks of this many members (block b from seed ``[seed, b]``, block 0 from
#: ``seed`` with ``min(n, SUBJECT_BLOCK)`` members: the same draws as ``sample_subjects(n, seed)`` up to
#: this size), so a chunk generates its own subjects and no run holds all of them.
SUBJECT_BLOCK = 1 << 16


def subjects_range(n: int, start: int, stop: int, seed: int = 0, female_fraction: Optional[float] = None
                   ) -> Dict[str, np.ndarray]:
    """Members ``[start, stop)`` of the population of ``n`` drawn by blocks (see :data:`SUBJECT_BLOCK`)."""
    parts = []
    for blk in range(start // SUBJECT_BLOCK, (stop - 1) // SUBJECT_BLOCK + 1):
        rows = min(SUBJECT_BLOCK, n - blk * SUBJECT_BLOCK)
        d = sample_subjects(rows, seed if blk == 0 else [seed, blk], female_fraction)
        lo, hi = max(start - blk * SUBJECT_BLOCK, 0), min(stop - blk * SUBJECT_BLOCK, rows)
        parts.append({k: v[lo:hi] for k, v in d.items()})
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    out["id"] = np.arange(start, stop)
    return out


def default_chunk_size(pilot: str) -> int:
    """Members per chunk: about a second of work per chunk (progress comes early, Dask balances)."""
    return 250 if pilot == "2dof" else 25


@dataclass(frozen=True)
class SubjectTask:
    """Picklable chunk evaluator: the subjects' pilots (factory) on the base vehicle.

    The task carries the factory itself (a module-level callable pickles by
    reference), so Dask worker processes need not have it registered.  It draws its own
    members (:func:`subjects_range`) and returns them with the results.
    """

    base: object
    factory: Callable
    n: int
    seed: int = 0
    female_fraction: Optional[float] = None
    engine: object = None
    settings: object = None     # PilotSettings passed as ``settings=`` (factories with ``takes_settings``)

    def fingerprint(self):
        name = f"{getattr(self.factory, '__module__', '')}.{getattr(self.factory, '__qualname__', repr(self.factory))}"
        return (repr(self.base), name, self.n, self.seed, self.female_fraction, repr(self.engine)) + \
            ((repr(self.settings),) if self.settings is not None else ())

    def warm_up(self) -> None:
        """Import the pilot and vehicle models and fill their per-process caches (the reference subject's
        equilibrium, the vehicle's Pade form) here: a local cluster forks its workers from this process
        (:func:`.runner.local_start_method`), so they start warm."""
        from .assemble import pilot_siso
        from .engine import EngineSettings
        from .sweep import evaluate_systems
        from fmu_src.body import REFERENCE   # the upper-body factory's cached Newton start
        make = self.factory if self.settings is None else functools.partial(self.factory, settings=self.settings)
        try:   # at the run's collective setting and recline: their reference equilibrium is the one cached
            ref = pilot_siso(make(Subject(-1, REFERENCE.gender, REFERENCE.stature, REFERENCE.mass)))
        except ValueError:
            return
        evaluate_systems(self.base, [ref], self.engine or EngineSettings())

    def __call__(self, start: int, stop: int) -> Dict[str, np.ndarray]:
        from .assemble import pilot_siso
        from .engine import EngineSettings
        from .sweep import evaluate_systems
        subjects = subjects_range(self.n, start, stop, self.seed, self.female_fraction)
        make = self.factory
        if self.settings is not None:
            make = functools.partial(make, settings=self.settings)
        warm = None
        if getattr(self.factory, "takes_warm_start", False):
            from fmu_src.body.compiled import WarmStart
            warm = WarmStart()
        # neighbours in (sex, stature, mass) one after the other: each Newton solve starts from the last
        order = np.lexsort((subjects["mass_kg"], subjects["stature_m"], subjects["female"]))
        pilots = [None] * (stop - start)
        for i in order:
            subj = Subject(int(subjects["id"][i]), "female" if subjects["female"][i] else "male",
                           float(subjects["stature_m"][i]), float(subjects["mass_kg"][i]))
            try:
                pilots[i] = pilot_siso(make(subj, warm=warm) if warm is not None else make(subj))
            except ValueError as exc:
                pilots[i] = f"pilot of subject {subj.id}: {exc}"
                if warm is not None:
                    warm.__init__()   # a failed solve is no start for the next
        out = evaluate_systems(self.base, pilots, self.engine or EngineSettings())
        out.update({f"member.{k}": subjects[k] for k in ("female", "stature_m", "mass_kg")})
        return out


# --------------------------------------------------------------------------- parameter uncertainty
@dataclass(frozen=True)
class ParameterDraws:
    """Draws of identified pilot parameters from their estimated covariance.

    Attributes
    ----------
    table : dict
        ``pilot.<name>`` -> array of drawn values (a sweep table).
    names, estimate, std : identified parameters, estimates and standard errors (parameter units).
    correlation : ndarray
    frf : str
        What the parameters were identified on.
    fit_percent : float
    """

    table: Dict[str, np.ndarray]
    names: Tuple[str, ...]
    estimate: Tuple[float, ...]
    std: Tuple[float, ...]
    correlation: np.ndarray
    frf: str
    fit_percent: float


def parameter_draws(n: int, seed: int = 0, frf_csv: Optional[str] = None, model: str = "2dof",
                    preset: str = "") -> ParameterDraws:
    """Identify ``model`` on a B2P FRF and draw ``n`` parameter sets from the estimate's covariance.

    Without ``frf_csv`` the FRF is the seed's H_BDFT_3 (Aresi et al. eq. 52,
    10 % collective) at 200 log-spaced points over 0.5-12 Hz.  The positive
    body parameters are identified in log space, so the draws are
    log-normal: ``ln p ~ N(ln p_hat, Sigma_z)`` with ``Sigma_z`` from the
    reported standard errors (``std_z = std_p / p``) and correlation.
    """
    from fmu_src.pilot import seed_data
    from fmu_src.pilot.presets import default_preset, resolve_pilot_params

    from couplings.identify import IdentificationSettings, identify_frf, read_frf_csv
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"number of draws must be an integer >= 1, got {n!r}")
    if frf_csv:
        f, H = read_frf_csv(frf_csv)
        what = f"B2P FRF from '{frf_csv}'"
    else:
        f = np.geomspace(0.5, 12.0, 200)
        s = 2j * np.pi * f
        num, den = seed_data.H_BDFT_3
        H = np.polyval(num, s) / np.polyval(den, s)
        what = ("seed H_BDFT_3 (Aresi et al. eq. 52, 10 % collective), 200 log-spaced points 0.5-12 Hz, "
                "relative weighting")
    fixed = resolve_pilot_params(model, preset or default_preset(model))
    res = identify_frf(f, H, IdentificationSettings(model=model, fixed_params=fixed, n_starts=4))
    names = res.free
    est = np.array([res.values[k] for k in names])
    std = np.array([res.std_errors[k] for k in names])
    bad = [k for k, v in zip(names, std) if not np.isfinite(v)]
    if bad:
        raise ValueError(f"identified parameter '{bad[0]}' has no finite standard error (at a search bound or not "
                         f"identifiable): its uncertainty cannot be sampled")
    std_z = std / est
    cov = np.asarray(res.correlation) * np.outer(std_z, std_z)
    z = np.random.default_rng(seed).multivariate_normal(np.log(est), cov, size=n, method="cholesky")
    table = {f"pilot.{k}": np.exp(z[:, i]) for i, k in enumerate(names)}
    return ParameterDraws(table, tuple(names), tuple(est.tolist()), tuple(std.tolist()), np.asarray(res.correlation),
                          f"{what}; identification fit {res.fit_percent:.3f} %", float(res.fit_percent))


# --------------------------------------------------------------------------- statistics
def bounce_probability(gcrit: np.ndarray, gearings: np.ndarray, confidence: float = 0.95,
                       method: str = "wilson") -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of members with G_crit < G and its binomial confidence interval (scipy ``binomtest``).

    Members without a defined G_crit (NaN) must be removed beforehand;
    ``inf`` (no destabilising gearing) counts as never bouncing.
    """
    from scipy.stats import binomtest
    g = np.asarray(gcrit, float)
    if np.any(np.isnan(g)):
        raise ValueError("G_crit contains NaN (undefined members): drop them before computing P(bounce)")
    n = g.size
    k = np.array([int(np.sum(g < G)) for G in gearings])
    lo, hi = np.empty(k.size), np.empty(k.size)
    for i, ki in enumerate(k):
        ci = binomtest(int(ki), n).proportion_ci(confidence_level=confidence, method=method)
        lo[i], hi[i] = ci.low, ci.high
    return k / n, lo, hi


@dataclass(frozen=True)
class RiskSummary:
    """P(bounce | G) statistics of one population (gearings in rad/rad)."""

    kind: str
    n: int
    n_excluded: int
    gcrit_quantiles: Dict[str, float]
    safe_gearing: Dict[str, Dict[str, float]]
    highest_risk: List[dict] = field(default_factory=list)

    def to_json_dict(self) -> dict:
        return {"kind": self.kind, "n_members": self.n, "n_excluded_undefined": self.n_excluded,
                "critical_gearing_quantiles": self.gcrit_quantiles, "safe_gearing": self.safe_gearing,
                "highest_risk": self.highest_risk, "units": {"gearing": "rad/rad"}}


def risk_summary(gcrit: np.ndarray, members: Mapping[str, np.ndarray], kind: str, levels=(0.95, 0.99),
                 n_worst: int = 10) -> RiskSummary:
    """Quantiles, the gearing keeping ``level`` of the members stable, and the highest-risk members.

    ``safe_gearing[level]``: ``empirical`` = the largest G with at most
    ``(1 - level) n`` members having G_crit < G (the order statistic);
    ``conservative`` = the largest G whose one-sided 95 % Clopper-Pearson
    upper bound on P(bounce) stays <= 1 - level (None when n is too small).
    """
    from scipy.special import betaincinv   # = scipy.stats.beta.ppf(q, a, b), without importing scipy.stats
    g = np.asarray(gcrit, float)
    keep = ~np.isnan(g)
    gs = np.sort(g[keep])
    n = gs.size
    if n == 0:
        raise ValueError("no member has a defined G_crit")
    q = {f"p{p:g}": float(np.quantile(gs, p / 100)) for p in (1, 5, 50, 95, 99)}
    safe = {}
    for level in levels:
        alpha = 1.0 - level
        k_emp = int(math.floor(alpha * n + 1e-9))
        emp = float(gs[min(k_emp, n - 1)])
        # largest k with the upper bound of k/n <= alpha: then G = gs[k] has exactly k members below it
        ks = np.arange(n)
        upper = betaincinv(ks + 1, n - ks, 0.95)
        ok = np.nonzero(upper <= alpha)[0]
        cons = float(gs[ok[-1]]) if ok.size else None
        safe[f"{100 * level:g}%"] = {"empirical": emp, "conservative_cp95": cons, "members_below_empirical": k_emp}
    order = np.argsort(np.where(keep, g, np.inf))[:n_worst]
    worst = [{"index": int(i), "critical_gearing": float(g[i]),
              **{k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in members.items()}} for i in order]
    return RiskSummary(kind, n, int((~keep).sum()), q, safe, worst)


def risk_summary_chunks(gcrit_chunks, member_at, kind: str, levels=(0.95, 0.99), n_worst: int = 10
                        ) -> RiskSummary:
    """:func:`risk_summary` computed out of core (identical numbers, one chunk in memory at a time).

    ``gcrit_chunks()`` returns a fresh iterator over the G_crit arrays of the chunks;
    ``member_at(i)`` the attributes of member ``i``.  Quantiles and the safe gearings are exact
    order statistics (:mod:`.outofcore`); the Clopper-Pearson bound is monotone in k, so its
    largest admissible k is found by bisection, not over all k.
    """
    from scipy.special import betaincinv   # beta.ppf(q, a, b); scipy.stats costs a population 0.5 s of import

    from .outofcore import order_statistics, quantiles, smallest
    n_nan = n = n_fin = 0
    for g in gcrit_chunks():
        nan = np.isnan(g)
        n_nan += int(nan.sum())
        n += int((~nan).sum())
        n_fin += int(np.isfinite(g).sum())
    if n == 0:
        raise ValueError("no member has a defined G_crit")

    def sorted_at(k: int) -> float:  # k-th smallest of the defined values (inf after the finite ones)
        return order_statistics(gcrit_chunks, [k])[k] if k < n_fin else math.inf
    if n_fin == n:
        q = {f"p{100 * p:g}": v for p, v in quantiles(gcrit_chunks, (0.01, 0.05, 0.5, 0.95, 0.99)).items()}
    else:   # some inf: numpy's quantile with inf, from the order statistics
        q = {}
        for p in (1, 5, 50, 95, 99):
            h = (n - 1) * p / 100
            i = int(math.floor(h))
            a, b = sorted_at(i), sorted_at(min(i + 1, n - 1))
            if a == b or h == i:
                q[f"p{p:g}"] = float(a)
            else:
                q[f"p{p:g}"] = math.inf if not math.isfinite(b) else float(a + (h - i) * (b - a))
    safe = {}
    for level in levels:
        alpha = 1.0 - level
        k_emp = int(math.floor(alpha * n + 1e-9))
        emp = float(sorted_at(min(k_emp, n - 1)))
        lo, hi = -1, n - 1          # largest k with beta.ppf(0.95, k + 1, n - k) <= alpha (monotone in k)
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if betaincinv(mid + 1, n - mid, 0.95) <= alpha:
                lo = mid
            else:
                hi = mid - 1
        cons = float(sorted_at(lo)) if lo >= 0 else None
        safe[f"{100 * level:g}%"] = {"empirical": emp, "conservative_cp95": cons, "members_below_empirical": k_emp}
    worst = [{"index": int(i), "critical_gearing": float(v), **member_at(int(i))}
             for i, v in smallest(gcrit_chunks, n_worst)]
    return RiskSummary(kind, n, n_nan, q, safe, worst)


# --------------------------------------------------------------------------- driver
#: Largest population whose arrays are held in memory (members, results) for the plots; larger ones
#: stream (population.csv and summary.json from the chunk files; the histogram as counts in CSV).
IN_MEMORY_MAX = 2_000_000
#: A-priori costs of one member (one core, s): an upper-body subject (bench/upper_body_factory.py,
#: fast path, plus its margins) and a 2-DoF parameter draw; output bytes per member.
COST_PER_SUBJECT_S = 0.03
COST_PER_DRAW_S = 4e-4
BYTES_PER_MEMBER = 700.0


@dataclass
class PopulationResult:
    kind: str
    members: Optional[Dict[str, np.ndarray]]
    results: Optional[Dict[str, np.ndarray]]
    summary: RiskSummary
    gearing: np.ndarray
    p_bounce: Tuple[np.ndarray, np.ndarray, np.ndarray]
    provenance: Dict[str, object]
    files: Dict[str, object] = field(default_factory=dict)
    store: object = None
    member_chunk: Optional[Callable[[int], Dict[str, np.ndarray]]] = None

    def chunks(self):
        """(members, results) per chunk, one chunk in memory at a time."""
        for k in range(self.store.n_chunks):
            yield self.member_chunk(k), self.store.load(k)


def population_estimate(pilot: str, n: int, run):
    from .runner import estimate_run
    return estimate_run(n, n, BYTES_PER_MEMBER, COST_PER_DRAW_S if pilot == "2dof" else COST_PER_SUBJECT_S, run,
                        noun="parameter draws" if pilot == "2dof" else "pilots")


def run_population(base, pilot: str, n: int, run, *, seed: int = 0, frf_csv: Optional[str] = None,
                   female_fraction: Optional[float] = None, ci_method: str = "wilson", engine=None,
                   draw: str = "subjects", pilot_settings=None) -> PopulationResult:
    """G_crit of ``n`` members on ``base``'s vehicle.

    ``pilot`` = '2dof': with ``draw='subjects'`` pilots from sampled subjects
    (:func:`two_dof_subject_table`), with ``draw='fit-covariance'`` the
    parameter uncertainty of one identification (:func:`parameter_draws`);
    any other name: a registered subject-scaled pilot factory.  ``pilot_settings``: the
    factory's :class:`~fmu_src.limbs.upper_body_pilot.PilotSettings` (``--collective-setting``,
    ``--recline``; None = its defaults), recorded in the provenance.

    Refused up front (one line with the estimate) when too large; chunks stream to ``run.out_dir``
    and the summary is computed out of core.
    """
    from .engine import EngineSettings
    from .runner import check_request, stream_chunks
    from .sweep import MarginsTask
    from fmu_src.pilot.models import MODEL_NAMES
    engine = engine or EngineSettings()
    if pilot in MODEL_NAMES and pilot != "2dof":
        raise ValueError(f"--pilot {pilot}: populations of parameter-preset pilots are implemented for the 2dof "
                         f"model (pilots from subjects, or its identified covariance); subject-scaled pilots need "
                         f"a registered factory")
    if draw not in TWO_DOF_DRAWS:
        raise ValueError(f"--draw must be one of {', '.join(TWO_DOF_DRAWS)}, got {draw!r}")
    if pilot != "2dof" and draw != "subjects":
        raise ValueError(f"--draw {draw} applies to --pilot 2dof only (got --pilot {pilot})")
    if frf_csv and not (pilot == "2dof" and draw == "fit-covariance"):
        raise ValueError("--frf applies to --pilot 2dof --draw fit-covariance only (the FRF the covariance comes from)")
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"number of members must be an integer >= 1, got {n!r}")
    if pilot != "2dof":
        factory = subject_factory(pilot)  # clear error before sampling
        if pilot_settings is not None and not getattr(factory, "takes_settings", False):
            raise ValueError(f"--collective-setting and --recline: the subject-scaled pilot model '{pilot}' "
                             f"takes no settings")
    elif pilot_settings is not None:
        raise ValueError("--collective-setting and --recline apply to the pilot model(s) upper-body, not to '2dof'")
    est = population_estimate(pilot, n, run)
    check_request(est, run, "population")
    if pilot == "2dof" and draw == "fit-covariance":
        draws = parameter_draws(n, seed, frf_csv, model=pilot, preset=base.pilot_preset)
        kind = "parameter uncertainty"
        store = stream_chunks(MarginsTask(base, draws.table, engine), n, run, prior_s=est.seconds)

        def member_chunk(k):
            lo, hi = store.bounds(k)
            return {key: v[lo:hi] for key, v in draws.table.items()}
        provenance = {"kind": kind, "what": "draws of the identified 2-DoF body parameters from the covariance "
                      "of one identification: estimation uncertainty of one fit, NOT pilot-to-pilot spread",
                      "identified_on": draws.frf, "parameters": list(draws.names),
                      "estimate": dict(zip(draws.names, draws.estimate)), "std_error": dict(zip(draws.names, draws.std))}
    elif pilot == "2dof":
        subjects = sample_subjects(n, seed, female_fraction)
        kind = "pilots"
        table, reasons = two_dof_subject_table(subjects, base.pilot_params())
        members_all = {"female": subjects["female"], "stature_m": subjects["stature_m"],
                       "mass_kg": subjects["mass_kg"], **table}
        store = stream_chunks(MarkedMarginsTask(MarginsTask(base, table, engine), reasons), n, run,
                              prior_s=est.seconds)

        def member_chunk(k):
            lo, hi = store.bounds(k)
            return {key: v[lo:hi] for key, v in members_all.items()}
        provenance = {"kind": kind, "pilot_model": "2dof", "pilot_preset": base.pilot_preset,
                      "what": "2-DoF pilots of sampled subjects: m_B and m_D of the seed fit scaled with the "
                              "subject's left-arm and trunk masses (fmu_src.body.scaling regressions, Zanoni et al. "
                              "2020 Appendix and eqs. 5-7, relative to the 84 kg reference subject); every other "
                              "parameter from the seed fit (stiffness, damping and posture not scaled)",
                      "survey": ANSUR_II.name, "survey_source": ANSUR_II.source,
                      "survey_population": ANSUR_II.population, "age_range_years": list(ANSUR_II.age_range_years),
                      "female_fraction": ANSUR_II.female_fraction if female_fraction is None else female_fraction}
    else:
        kind = "pilots"
        store = stream_chunks(SubjectTask(base, factory, n, seed, female_fraction, engine, pilot_settings), n, run,
                              prior_s=est.seconds)

        def member_chunk(k):
            return {key[len("member."):]: store.column(k, key)
                    for key in ("member.female", "member.stature_m", "member.mass_kg")}
        provenance = {"kind": kind, "pilot_model": pilot,
                      **(settings_record(pilot_settings) if getattr(factory, "takes_settings", False) else {}),
                      "survey": ANSUR_II.name, "survey_source": ANSUR_II.source,
                      "survey_population": ANSUR_II.population, "age_range_years": list(ANSUR_II.age_range_years),
                      "female_fraction": ANSUR_II.female_fraction if female_fraction is None else female_fraction}

    def gcrit_chunks():
        return store.columns("critical_gearing")

    def member_at(i):
        k = i // store.chunk_size
        m = member_chunk(k)
        j = i - store.bounds(k)[0]
        return {key: (v[j].item() if hasattr(v[j], "item") else v[j]) for key, v in m.items()}
    summary = risk_summary_chunks(gcrit_chunks, member_at, kind)
    from .outofcore import count_below, finite_range
    n_fin, lo, hi = finite_range(gcrit_chunks)
    lo, hi = (lo, hi) if n_fin else (0.1, 1.0)
    pad = max(0.2 * (hi - lo), 1e-6 * hi)
    grid = np.linspace(max(lo - pad, 1e-9), hi + pad, 401)
    p = _p_bounce_from_counts(count_below(gcrit_chunks, grid), summary.n, ci_method)
    provenance.update(vehicle=base.vehicle, actuator_tau_s=base.actuator_tau, delay_s=base.delay,
                      include_coning=base.include_coning, confidence_interval=f"95 % {ci_method} (scipy binomtest)",
                      seed=seed)
    members = results = None
    if n <= IN_MEMORY_MAX:
        results = store.concatenate()
        parts = [member_chunk(k) for k in range(store.n_chunks)]
        members = {key: np.concatenate([q[key] for q in parts]) for key in parts[0]}
        results = {k: v for k, v in results.items() if not k.startswith("member.")}
    return PopulationResult(kind, members, results, summary, grid, p, provenance, store=store,
                            member_chunk=member_chunk)


def wilson_interval(k: np.ndarray, n: int, confidence: float = 0.95) -> Tuple[np.ndarray, np.ndarray]:
    """Two-sided Wilson score interval of ``k`` successes in ``n`` for every count at once: the arithmetic of
    scipy's ``binomtest(k, n).proportion_ci(confidence, method="wilson")`` (Newcombe 1998), element-wise
    (equal to it; one call instead of one test object, with its p-value, per count)."""
    from scipy.special import ndtri
    k = np.asarray(k, float)
    p = k / n
    z = ndtri(0.5 + 0.5 * confidence)
    denom = 2 * (n + z ** 2)
    center = (2 * n * p + z ** 2) / denom
    delta = z / denom * np.sqrt(4 * n * p * (1 - p) + z ** 2)
    return np.where(k == 0, 0.0, center - delta), np.where(k == n, 1.0, center + delta)


def _p_bounce_from_counts(k: np.ndarray, n: int, method: str):
    """:func:`bounce_probability` from the counts ``k`` of members below each gearing."""
    if method == "wilson":
        lo, hi = wilson_interval(k, n, 0.95)
        return k / n, lo, hi
    from scipy.stats import binomtest
    lo, hi = np.empty(k.size), np.empty(k.size)
    for i, ki in enumerate(k):
        ci = binomtest(int(ki), n).proportion_ci(confidence_level=0.95, method=method)
        lo[i], hi[i] = ci.low, ci.high
    return k / n, lo, hi


def write_population(res: PopulationResult, out_dir) -> PopulationResult:
    """population.csv, p_bounce.csv, summary.json, p_bounce.png, gcrit_hist.png."""
    import csv
    import json
    from pathlib import Path

    from . import plots
    from .sweep import status_name
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    what = "parameter draws" if res.kind == "parameter uncertainty" else "pilots"
    label = ("2-DoF parameter uncertainty (estimation uncertainty of one fit, not pilots)"
             if res.kind == "parameter uncertainty" else
             f"{res.summary.n} sampled pilots (ANSUR II, {res.provenance.get('pilot_model', '')} pilot model"
             + (f", collective {res.provenance['pilot_collective_setting_percent']:g} %, recline "
                f"{res.provenance['pilot_recline_deg']:g} deg" if "pilot_recline_deg" in res.provenance else "")
             + ")")
    files = {}
    path = out / "population.csv"
    fields_ = ["critical_gearing", "phase_crossover_hz", "bounce_frequency_hz", "bounce_damping",
               "branch_frequency_hz", "branch_damping"]
    from fmu_src.atomic import atomic_path
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:   # streamed from the chunk files
        w = csv.writer(fh)
        i0, cols = 0, None
        for members, r in res.chunks():
            if cols is None:
                cols = list(members)
                w.writerow(["member"] + cols + fields_ + ["status_name", "reason"])
            m = r["status"].size
            w.writerows(zip(range(i0, i0 + m), *[members[c].tolist() for c in cols],
                            *[[repr(float(v)) for v in r[f]] for f in fields_],
                            [status_name(c) for c in r["status"]], r["reason"].tolist()))
            i0 += m
    files["members_csv"] = path
    path = out / "p_bounce.csv"
    p, lo, hi = res.p_bounce
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["gearing_rad_per_rad", "p_bounce", "ci_low", "ci_high"])
        for row in zip(res.gearing, p, lo, hi):
            w.writerow([repr(float(v)) for v in row])
    files["p_bounce_csv"] = path
    safe = res.summary.safe_gearing
    marks = [(v["empirical"], f"{k} of {what} stable: G = {v['empirical']:.6g}") for k, v in safe.items()]
    files["p_bounce_png"] = plots.bounce_probability(res.gearing, p, lo, hi, out / "p_bounce.png", marks=marks,
                                                     what=what, title=f"P(bounce | G), vehicle {res.provenance['vehicle']}\n"
                                                     f"{label}")
    if res.results is not None:
        groups = None
        if "female" in res.members:
            groups = {"women": np.asarray(res.members["female"], bool),
                      "men": ~np.asarray(res.members["female"], bool)}
        files["gcrit_hist_png"] = plots.gcrit_histogram(
            res.results["critical_gearing"], out / "gcrit_hist.png", what=what,
            title=f"$G_{{crit}}$ distribution, vehicle {res.provenance['vehicle']}\n{label}", groups=groups)
    else:   # too many members to plot from memory: the histogram as counts, computed out of core
        from .outofcore import histogram
        edges = np.linspace(res.gearing[0], res.gearing[-1], 81)
        counts = histogram(lambda: res.store.columns("critical_gearing"), edges)
        path = out / "gcrit_hist.csv"
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["bin_low_rad_per_rad", "bin_high_rad_per_rad", f"number_of_{what.replace(' ', '_')}"])
            w.writerows(zip(edges[:-1].tolist(), edges[1:].tolist(), counts.tolist()))
        files["gcrit_hist_csv"] = path
    path = out / "summary.json"
    data = {"provenance": res.provenance, **res.summary.to_json_dict(),
            "files": {k: str(v) for k, v in files.items()}}
    path.write_text(json.dumps(data, indent=2, default=float) + "\n")
    files["summary_json"] = path
    import dataclasses
    return dataclasses.replace(res, files=files)
