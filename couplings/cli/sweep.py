"""``pilotfmu sweep``, ``pilotfmu population``, ``pilotfmu sensitivity``: batch bounce studies."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from couplings.cli.options import (
    FRACTION,
    INPUT_FILE,
    PILOT_PRESET,
    VEHICLE,
    NON_NEGATIVE,
    NON_NEGATIVE_INT,
    OUTPUT_DIR,
    PARAMETER_NAMES,
    POSITIVE,
    POSITIVE_INT,
    Text,
    add_upper_body_setting_options,
    upper_body_setting_kwargs,
    upper_body_settings_from,
)

__all__ = ["register"]

_SWEEP_EPILOG = """examples:
  pilotfmu sweep --vary gearing=0.1:1.0:46 --vary actuator_tau=0:0.05:11 --vary delay=0:0.04:5 --vehicle puma
  pilotfmu sweep --vary actuator_tau=0:0.05:21 --vary delay=0:0.1:21 --map actuator_tau,delay --out build/sweep
  pilotfmu sweep --vary pilot.k_D=4e4:9e4 --vary vehicle.rotor_speed=24:30 --sample lhs --n 5000 --out build/lhs
  pilotfmu sweep --vary delay=0:0.1:101 --scheduler tcp://10.0.0.5:8786      # an existing Dask cluster
  pilotfmu sweep ... --out build/sweep --resume                              # continue an interrupted run
  pilotfmu sweep --pilot upper-body --vary subject.mass=60:100:5             # the whole upper body, by mass
  pilotfmu sweep --pilot upper-body --subject table2-1 --vary subject.gender=male,female --vary delay=0:0.08:5
  pilotfmu sweep --pilot upper-body --vary subject.stature=1.55:1.95 --vary subject.gender=male:0.67,female:0.33 \
                 --sample lhs --n 200                                        # gender drawn with those shares

Parameters: gearing (rad/rad), actuator_tau (s), delay (s), apparent_mass_factor (-),
pilot.<field> of the pilot model (pilot.k_D, pilot.m_B ...), vehicle.<field> of the
vehicle preset (vehicle.rotor_speed, vehicle.mass ...); with --pilot upper-body
subject.mass (kg), subject.stature (m), subject.age (y), subject.gender (categorical).
NAME=START:STOP:NUM (grid, inclusive), NAME=V1,V2,... (grid), NAME=LOW:HIGH (random / lhs).
Subjects outside the model's validity or without an equilibrium are rows with status
invalid_parameters and the reason.
Writes OUT/results.csv, OUT/results.nc (NetCDF-4, open with xarray.open_dataset),
OUT/stability_map.png (G_crit contours, bounce-prone region), OUT/summary.json; above
2 000 000 configurations only results.csv and summary.json (streamed, see docs/sweeps.md).
A run whose output would not fit on the disk, or estimated above --time-limit without --yes,
is refused before any work with one line giving the estimate.  Ctrl-C stops it; --resume
continues.
G_crit is the smallest destabilising gearing of L = -G P V (couplings.analysis.loop).
"""


def _check_pilot(text: str) -> None:
    """A pilot model, or (population) a registered subject-scaled pilot factory."""
    from fmu_src.pilot.models import MODEL_NAMES
    from couplings.batch.population import SUBJECT_PILOT_FACTORIES
    if text not in MODEL_NAMES and text not in SUBJECT_PILOT_FACTORIES:
        raise ValueError(f"unknown pilot model: no pilot model and no subject-scaled pilot model {text!r} (pilot "
                         f"models: {', '.join(MODEL_NAMES)}; subject-scaled: {', '.join(SUBJECT_PILOT_FACTORIES)})")


def _check_scheduler(text: str) -> None:
    import re
    if text not in ("local", "serial") and not re.fullmatch(r"(\w+://)?[\w.\-\[\]:]+:\d+", text):
        raise ValueError(f"expected 'local', 'serial' or a Dask scheduler address such as tcp://host:8786, "
                         f"got {text!r}")


def _check_vary(text: str) -> None:
    from couplings.batch.sweep import parse_vary
    parse_vary(text)


def _add_base_args(p: argparse.ArgumentParser, subject: bool = True) -> None:
    p.add_argument("--pilot", default="2dof", metavar="MODEL", type=Text(_check_pilot, "pilot model"), help="pilot model: 1dof, 2dof, geometric, upper-body "
                   "(the whole upper body of --subject; subject.<field> can be varied) (default 2dof)")
    if subject:
        from couplings.cli.options import add_subject_option
        add_subject_option(p)
    p.add_argument("--pilot-preset", default="", metavar="NAME|FILE", type=PILOT_PRESET, help="pilot preset or preset file")
    p.add_argument("--vehicle", default="puma", metavar="NAME|FILE", type=VEHICLE, help="vehicle preset or file (default puma)")
    p.add_argument("--gearing", type=POSITIVE.in_("rad/rad"), default=0.3, help="run gearing G when not varied (rad/rad, default 0.3)")
    p.add_argument("--actuator-tau", type=NON_NEGATIVE.in_("s"), default=0.0, metavar="S", help="actuator time constant (s)")
    p.add_argument("--delay", type=NON_NEGATIVE.in_("s"), default=0.0, metavar="S", help="pitch delay (s, Pade 4)")
    p.add_argument("--no-coning", action="store_true", help="vehicle without the coning degree of freedom")
    p.add_argument("--quasi-steady-inflow", action="store_true", help="quasi-steady instead of Pitt-Peters inflow")


def _add_run_args(p: argparse.ArgumentParser, chunk: int) -> None:
    p.add_argument("--out", default="", metavar="DIR", type=OUTPUT_DIR, help="output directory")
    p.add_argument("--chunk-size", type=POSITIVE_INT, default=chunk, help=f"configurations per chunk (default {chunk or 'auto: about 1 s of work per chunk'})")
    p.add_argument("--scheduler", default="local", metavar="ADDRESS", type=Text(_check_scheduler, "scheduler"),
                   help="'local' (Dask cluster on this machine, default), 'serial' (no Dask) or a Dask "
                        "scheduler address, e.g. tcp://host:8786")
    p.add_argument("--workers", type=POSITIVE_INT, default=None, help="workers of the local cluster (default: CPU count)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out (keeps finished chunks)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--yes", action="store_true", help="run even if the estimated time exceeds --time-limit")
    p.add_argument("--time-limit", type=POSITIVE.in_("s"), default=600.0, metavar="S",
                   help="estimated run time above which --yes is needed (s, default 600); a run whose output "
                        "would not fit on the disk is refused in any case")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _base_study(args):
    from couplings.analysis.study import BounceStudy
    return BounceStudy(pilot_model=args.pilot, pilot_preset=args.pilot_preset, vehicle=args.vehicle,
                       gearing=args.gearing, include_coning=not args.no_coning,
                       quasi_steady_inflow=args.quasi_steady_inflow, actuator_tau=args.actuator_tau, delay=args.delay,
                       pilot_subject=getattr(args, "subject", "") or "", **upper_body_setting_kwargs(args))


def _run_settings(args, out_dir: Path, chunk_size=None):
    from couplings.batch import plots
    from couplings.batch.runner import RunSettings
    # The plots' imports and font set-up run while the workers compute (they follow the run otherwise).
    return RunSettings(out_dir=out_dir, chunk_size=chunk_size or args.chunk_size, scheduler=args.scheduler,
                       workers=args.workers, resume=args.resume, progress=not args.no_progress, yes=args.yes,
                       time_limit_s=args.time_limit, while_running=plots.warm_up)


def cmd_sweep(args) -> int:
    from couplings.batch.sweep import SweepSpec, parse_varies, run_sweep, write_outputs
    spec = SweepSpec(base=_base_study(args), vary=parse_varies(args.vary), mode=args.sample,
                     n=args.n, seed=args.seed)
    out = Path(args.out or "build/sweep")
    res = write_outputs(run_sweep(spec, _run_settings(args, out)),
                        out, tuple(a.strip() for a in args.map.split(",")) if args.map else ())
    s = res.summary()
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    print(f"{s['n_configurations']} configurations; status: "
          + ", ".join(f"{k} {v}" for k, v in s["status_counts"].items() if v))
    if s["critical_gearing_min"] is not None:
        worst = {k: v for k, v in s["worst_configuration"].items() if k != "critical_gearing"}
        where = ("; worst at " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                           for k, v in worst.items())) if worst else \
            " (only the gearing varies, and G_crit does not depend on it)"
        print(f"G_crit {s['critical_gearing_min']:.4g} .. {s['critical_gearing_max']:.4g} rad/rad{where}")
    print(f"bounce-prone configurations (G >= G_crit): {s['n_bounce_prone']}")
    for k, v in s["files"].items():
        print(f"  {k}: {v}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sweep", help="G_crit, bounce mode and stability maps over a grid or sample of study "
                       "parameters (vectorised, on Dask)", epilog=_SWEEP_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vary", action="append", default=[], metavar="NAME=RANGE", required=True, type=Text(_check_vary, "vary"),
                   help="parameter and values (repeat for each parameter)")
    p.add_argument("--sample", choices=("grid", "random", "lhs"), default="grid",
                   help="grid (default), uniform random or Latin-hypercube sampling of the bounds")
    p.add_argument("-n", "--n", type=POSITIVE_INT, default=1000, help="samples for random / lhs (default 1000)")
    p.add_argument("--seed", type=NON_NEGATIVE_INT, default=0, help="sampling seed (default 0)")
    p.add_argument("--map", default="", metavar="X[,Y]", type=PARAMETER_NAMES, help="parameters on the map axes (default: the first two)")
    _add_base_args(p)
    _add_run_args(p, 2000)
    p.set_defaults(func=cmd_sweep)
    _register_population(sub)
    _register_sensitivity(sub)


_POP_EPILOG = """examples:
  pilotfmu population --pilot 2dof --n 1000 --vehicle puma --out build/pop   # 2-DoF pilots of ANSUR II subjects
  pilotfmu population --pilot 2dof --draw fit-covariance --frf my_b2p.csv --n 2000 --delay 0.04 --scheduler serial
  pilotfmu population --subjects-only --n 1000 --out build/subjects   # ANSUR II stature/mass by sex
  pilotfmu population --pilot upper-body --n 1000 --vehicle puma   # sampled pilots, whole upper body
  pilotfmu population --pilot upper-body --n 1000 --collective-setting 10 --recline 15 --out build/pop10
                                      # the same pilots at 10 % collective, backrest reclined 15 deg

--pilot 2dof (--draw subjects, the default): 2-DoF pilots of subjects sampled from ANSUR II,
the seed fit's m_B and m_D scaled with each subject's left-arm and trunk masses (segment-mass
regressions of fmu_src.body.scaling), every other parameter the seed fit's (docs/sweeps.md).
--pilot 2dof --draw fit-covariance: draws of the 2-DoF model's identified body parameters from
the covariance of one identification (seed H_BDFT_3 by default, or --frf): PARAMETER
UNCERTAINTY of one fit, not pilot-to-pilot spread; every output is labelled so.  --pilot upper-body (or another
registered subject-scaled pilot factory): subjects sampled from ANSUR II (Gordon et al. 2014,
NATICK/TR-15/007; US Army personnel aged 17-58), stature and mass by sex; every member at
--collective-setting (default 50 %) and --recline (default 10 deg), recorded in summary.json
(provenance.pilot_collective_setting_percent, pilot_recline_deg).
Reports the G_crit distribution, P(bounce | G) = fraction with G_crit < G with a 95 %
Wilson (or --ci exact: Clopper-Pearson) interval, the gearing keeping 95 % and 99 % stable
(empirical and Clopper-Pearson conservative) and the highest-risk members.
Writes OUT/population.csv, p_bounce.csv, summary.json, p_bounce.png, gcrit_hist.png.
"""


def cmd_population(args) -> int:
    import time

    from couplings.batch.population import format_quantiles, run_population, sample_subjects, write_population
    out = Path(args.out or "build/population")
    if args.subjects_only:
        import csv
        if upper_body_setting_kwargs(args):
            raise ValueError("--collective-setting and --recline set the pilot model; --subjects-only builds none")
        s = sample_subjects(args.n, args.seed, args.female_fraction)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "subjects.csv"
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["id", "sex", "stature_m", "mass_kg"])
            for i in range(args.n):
                w.writerow([i, "female" if s["female"][i] else "male", f"{s['stature_m'][i]:.4f}",
                            f"{s['mass_kg'][i]:.2f}"])
        print(f"{args.n} subjects (ANSUR II, ages 17-58) written to {path}")
        return 0
    from fmu_src.pilot.models import MODEL_NAMES
    settings = None
    if args.pilot not in MODEL_NAMES:     # a subject-scaled pilot factory: the base pilot model is unused
        settings = upper_body_settings_from(args, args.pilot)   # its collective setting and recline
        args = argparse.Namespace(**{**vars(args), "pilot": "2dof", "factory": args.pilot,
                                     "collective_setting": None, "recline": None})
    base = _base_study(args)
    pilot = getattr(args, "factory", args.pilot)
    from couplings.batch.population import default_chunk_size
    t0 = time.perf_counter()
    res = write_population(run_population(base, pilot, args.n, _run_settings(args, out, default_chunk_size(pilot)
                                                                              if args.chunk_size is None else None),
                                          seed=args.seed,
                                          frf_csv=args.frf or None, female_fraction=args.female_fraction,
                                          ci_method=args.ci, draw=args.draw, pilot_settings=settings), out)
    wall = time.perf_counter() - t0
    data = res.summary.to_json_dict()
    data["wall_time_s"] = wall
    data["files"] = {k: str(v) for k, v in res.files.items()}
    data["provenance"] = res.provenance
    if args.json:
        print(json.dumps(data, indent=2, default=float))
        return 0
    what = "parameter draws (estimation uncertainty of one fit, not pilots)" if res.kind == "parameter uncertainty" \
        else "pilots"
    safe = res.summary.safe_gearing
    # enough digits that different quantiles (and safe gearings) print differently
    q = format_quantiles({**res.summary.gcrit_quantiles, **{f"{lv} {k}": v[k] for lv, v in safe.items()
                                                            for k in ("empirical", "conservative_cp95")}})
    prov = res.provenance
    if "pilot_recline_deg" in prov:
        what += (f" ({prov['pilot_model']}, collective {prov['pilot_collective_setting_percent']:g} %, recline "
                 f"{prov['pilot_recline_deg']:g} deg)")
    print(f"{res.summary.n} {what} on {base.vehicle} in {wall:.1f} s; G_crit p1 {q['p1']}, p5 {q['p5']}, "
          f"median {q['p50']}, p95 {q['p95']}, p99 {q['p99']} rad/rad ({res.summary.n_excluded} undefined, excluded)")
    for level, v in safe.items():
        cons = v["conservative_cp95"]
        print(f"  gearing keeping {level} stable: {q[f'{level} empirical']} rad/rad (conservative, 95 % CP: "
              f"{'n too small' if cons is None else q[f'{level} conservative_cp95']})")
    w = res.summary.highest_risk[0]
    print("  highest risk: " + ", ".join(f"{k}={v:.5g}" if isinstance(v, float) else f"{k}={v}"
                                         for k, v in w.items()))
    for k, v in res.files.items():
        print(f"  {k}: {v}")
    return 0


def _register_population(sub) -> None:
    p = sub.add_parser("population", help="P(bounce | G) over sampled pilots or the 2-DoF parameter uncertainty",
                       epilog=_POP_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-n", "--n", type=POSITIVE_INT, default=1000, help="members (default 1000)")
    p.add_argument("--seed", type=NON_NEGATIVE_INT, default=0, help="sampling seed")
    p.add_argument("--draw", choices=("subjects", "fit-covariance"), default="subjects",
                   help="2-DoF populations: 'subjects' = pilots of sampled subjects (default); 'fit-covariance' = "
                        "the parameter uncertainty of one identification (not pilots)")
    p.add_argument("--frf", default="", metavar="CSV", type=INPUT_FILE,
                   help="--draw fit-covariance: B2P FRF to identify on (default seed H_BDFT_3)")
    p.add_argument("--female-fraction", type=FRACTION, default=None, help="share of women (default ANSUR II's 0.327)")
    p.add_argument("--ci", choices=("wilson", "exact"), default="wilson", help="confidence interval method")
    p.add_argument("--subjects-only", action="store_true", help="only sample and write the subjects")
    _add_base_args(p, subject=False)
    add_upper_body_setting_options(p)
    _add_run_args(p, None)
    p.set_defaults(func=cmd_population)


_SENS_EPILOG = """examples:
  pilotfmu sensitivity --vary pilot.k_D=5.15e4:7.73e4 --vary pilot.m_D=33:50 --vary pilot.c_D=1800:2700 \\
                       --vary actuator_tau=0:0.05 --vary delay=0:0.08 --vary vehicle.rotor_speed=25.6:28.4 --out build/sens
  pilotfmu sensitivity --vary delay=0:0.1 --vary actuator_tau=0:0.1 --n 1024 --no-worst-case --json
  pilotfmu sensitivity --pilot upper-body --collective-setting 10 --recline 15 --vary subject.mass=60:100 \
                       --vary subject.stature=1.6:1.9 --vary delay=0:0.08 --n 64 --out build/sens10

Sobol first-order and total indices of G_crit (SALib, Saltelli/Sobol' sampling with N (D+2)
configurations, 95 % bootstrap intervals) over the box given by the --vary bounds, and the
worst-case (smallest) G_crit over the box by differential evolution on the vectorised engine,
compared with the smallest G_crit among the Sobol samples.  --pilot upper-body: the whole upper
body of --subject (subject.<field> can be varied) at --collective-setting (default 50 %) and
--recline (default 10 deg), recorded in sensitivity.json ("pilot").  Writes OUT/sensitivity.json,
OUT/sobol.csv, OUT/sobol.png.
"""


def cmd_sensitivity(args) -> int:
    from couplings.batch import plots
    from couplings.batch.sensitivity import sobol_indices, worst_case
    from couplings.batch.sweep import parse_varies
    base = _base_study(args)
    bounds = {}
    for v in parse_varies(args.vary):
        if v.bounds is None or not v.bounds[1] > v.bounds[0]:
            raise ValueError(f"parameter '{v.name}': sensitivity needs LOW:HIGH bounds")
        bounds[v.name] = v.bounds
    out = Path(args.out or "build/sensitivity")
    out.mkdir(parents=True, exist_ok=True)
    s = sobol_indices(base, bounds, n_base=args.n, seed=args.seed, run=_run_settings(args, out))
    data = {"sobol": s.to_json_dict(), "box": {k: list(v) for k, v in bounds.items()}}
    from couplings.analysis.linear import is_subject_pilot
    if is_subject_pilot(base.pilot_model):   # the fixed setting the box is explored at
        from couplings.batch.population import settings_record
        data["pilot"] = {"model": base.pilot_model, "subject": base.pilot_subject or "reference",
                         **settings_record(base.pilot_settings())}
    if not args.no_worst_case:
        w = worst_case(base, bounds, seed=args.seed, maxiter=args.maxiter)
        data["worst_case"] = w.to_json_dict()
        data["worst_case_vs_sampled_minimum"] = w.critical_gearing / s.sampled_minimum()["critical_gearing"]
    with open(out / "sobol.csv", "w") as fh:
        fh.write("parameter,S1,S1_conf95,ST,ST_conf95\n")
        for row in zip(s.names, s.S1, s.S1_conf, s.ST, s.ST_conf):
            fh.write(",".join([row[0]] + [repr(float(v)) for v in row[1:]]) + "\n")
    png = plots.sobol_bars(s.names, s.S1, s.S1_conf, s.ST, s.ST_conf, out / "sobol.png",
                           title=f"What drives {'$G_{crit}$' if s.output == 'critical_gearing' else '$1/G_{crit}$'} "
                                 f"(Sobol, {s.n_evaluations} configurations, vehicle {base.vehicle}; "
                                 f"95 % bootstrap intervals)")
    data["files"] = {"json": str(out / "sensitivity.json"), "csv": str(out / "sobol.csv"), "png": str(png)}
    (out / "sensitivity.json").write_text(json.dumps(data, indent=2) + "\n")
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    where = ""
    if "pilot" in data:
        pl = data["pilot"]
        where = (f"; pilot {pl['model']} ({pl['subject']}), collective {pl['pilot_collective_setting_percent']:g} %, "
                 f"recline {pl['pilot_recline_deg']:g} deg")
    print(f"Sobol indices of {s.output} ({s.n_evaluations} configurations{where}):")
    for n, a, b, c, d in zip(s.names, s.S1, s.S1_conf, s.ST, s.ST_conf):
        print(f"  {n:24s} S1 {a:6.3f} +- {b:5.3f}   ST {c:6.3f} +- {d:5.3f}")
    sm = s.sampled_minimum()
    print(f"smallest sampled G_crit {sm['critical_gearing']:.5g} rad/rad")
    if "worst_case" in data:
        w = data["worst_case"]
        print(f"worst case (differential evolution, {w['n_evaluations']} evaluations): G_crit "
              f"{w['critical_gearing']:.5g} rad/rad at " + ", ".join(f"{k}={v:.4g}" for k, v in w["parameters"].items()))
    for k, v in data["files"].items():
        print(f"  {k}: {v}")
    return 0


def _register_sensitivity(sub) -> None:
    p = sub.add_parser("sensitivity", help="Sobol indices of G_crit (SALib) and the worst case over a parameter box",
                       epilog=_SENS_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vary", action="append", default=[], metavar="NAME=LOW:HIGH", required=True, type=Text(_check_vary, "vary"),
                   help="parameter and its range (repeat)")
    p.add_argument("-n", "--n", type=POSITIVE_INT, default=512, help="Sobol base sample size, a power of 2 (default 512)")
    p.add_argument("--seed", type=NON_NEGATIVE_INT, default=0, help="sampling / optimiser seed")
    p.add_argument("--maxiter", type=POSITIVE_INT, default=60, help="differential-evolution generations (default 60)")
    p.add_argument("--no-worst-case", action="store_true", help="skip the worst-case optimisation")
    _add_base_args(p)
    _add_run_args(p, 2000)
    p.set_defaults(func=cmd_sensitivity)
