"""Particle-level verification suite: ``grainlab verify``.

Benchmarks of Chung & Ooi (2011), "Benchmark tests for verifying discrete element modelling
codes at particle impact level", Granular Matter 13, 643-656 (Tests 1-4), and conservation and
ledger checks. Every case is a function returning a structured result (a dataclass with the
measured and expected numbers and a list of ``Check`` rows); ``run_verification`` runs them all
and prints one table.

Conventions (SI units, float64):

* Time step dt = C * T_R with T_R the Rayleigh time of the sphere (``dem_core.integrate``).
  The suite runs at ``DEFAULT_COURANT`` unless told otherwise. The choice is set by the
  tightest case: the oblique impact at 5 degrees (Test 4), where the contact sticks first, so
  the rebound spin integrates the Mindlin spring (second order in dt, see
  ``impact_reference.convergence``); at C = 0.05 (88 steps per contact) it is within 0.12 %
  of the oracle. The Hertz quantities of Tests 1-2 are within 0.02 % at C = 0.05.
* Measurements are taken from the solver's own state: positions and velocities
  (``Simulation.state_by_id``), contact forces (``Simulation.contacts``) and the ledger
  (``Simulation.energies``), one step at a time where a time history is needed.
* Tolerances are those of the test suite (``tests/tolerances.py`` holds the same numbers):
  0.5 % for Hertz quantities, 1 % for restitution and the rolling-friction stop time, 2 % for
  the oblique impacts, 1e-3 for the sliding-friction ledger.

The modules: ``common`` (the Courant number, tolerances, set-ups and the ``Check`` row),
``impacts`` (Tests 1-4), ``conservation`` (momentum, energy), ``ledger`` (sliding and rolling
friction, the ledger orders) and ``closure`` (``grainlab verify --closure``). The suite's driver
and its table are here, and every name of the modules is importable from ``lab.verification``.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from dem_core.watchdog import MIN_STEPS_PER_CONTACT
from lab.impact_reference import convergence as ledger_convergence
from lab.impact_reference import ORDER_MIN, oblique_reference, print_convergence  # noqa: F401

# every name of the modules, importable from lab.verification; the suite below looks the cases
# up here (a test replaces them with stubs)
from .closure import closure_convergence  # noqa: F401
from .common import (DEFAULT_COURANT, ENERGY_COURANTS, PUBLISHED, T1_RADIUS, T1_SPEED, T2_RADIUS,  # noqa: F401
                     T2_SPEED, T3_RADIUS, T3_RESTITUTIONS, T3_SPEED, T3_SPEED_FACTORS, T4_ANGLES, T4_FRICTION,
                     T4_QUICK_ANGLES, T4_RADIUS, T4_RESTITUTION, T4_RIGID_MIN_ANGLE, T4_SPEED, TOL_ENERGY_DRIFT,
                     TOL_ENERGY_ORDER, TOL_HERTZ, TOL_OBLIQUE, TOL_RESTITUTION, TOL_ROLLING, TOL_ROUND_OFF,
                     TOL_SLIDING, Check, _courant)
from .conservation import (ENERGY_MATERIAL, MOMENTUM_COURANT, MOMENTUM_MATERIAL, EnergyResult,  # noqa: F401
                           MomentumResult, _energy_gas, _total_energy, energy_conservation,
                           momentum_conservation)
from .impacts import (HertzResult, ObliqueResult, RestitutionResult, _contact_interval,  # noqa: F401
                      _hertz_result, _run_until_separated, _trace_impact, hertz_sphere_wall, hertz_two_spheres,
                      oblique_impact, oblique_oracle, restitution, rigid_body_sliding)
from .ledger import (LEDGER_PHASES, LEDGER_QUICK_PHASES, ROLL_FRICTION, ROLL_RADIUS, ROLL_SPIN,  # noqa: F401
                     SLIDE_FRICTION, SLIDE_MATERIAL, SLIDE_RADIUS, SLIDE_SPEED, RollingResult, SlidingResult,
                     order_checks, rolling_friction, sliding_friction)


def _fmt(x):
    if isinstance(x, float) and (math.isinf(x) or math.isnan(x)):
        return str(x)
    return f"{x:.6g}"


def print_table(checks, out=sys.stdout, header=""):
    cols = ("case", "quantity", "expected", "measured", "rel. error", "tolerance", "steps/contact", "result")
    rows = []
    for c in checks:
        err = _fmt(c.error) + {"abs": " (abs)", "min": " (below)"}.get(c.mode, "")
        steps = f"{c.steps:.0f}" if np.isfinite(c.steps) else "-"
        rows.append((c.case, c.quantity, _fmt(c.expected), _fmt(c.measured), err,
                     _fmt(c.tolerance), steps, "pass" if c.passed else "FAIL"))
    widths = [max(len(cols[k]), *(len(r[k]) for r in rows)) if rows else len(cols[k]) for k in range(len(cols))]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    if header:
        print(header, file=out)
    print(line.format(*cols), file=out)
    print("  ".join("-" * w for w in widths), file=out)
    for r in rows:
        print(line.format(*r), file=out)


def run_verification(courant=None, quick=False, out=sys.stdout) -> bool:
    """Run every case, print one table, return True only if every row passes.

    ``courant``: the Courant number of the impact, sliding and rolling cases (default
    ``DEFAULT_COURANT``); the energy case runs at ``ENERGY_COURANTS`` by default, or at
    (courant, courant / 2) when one is given. ``quick``: Test 3 at 3.9 m/s only, Test 4 at
    five angles, and a shorter energy run (2e4 steps).
    """
    import warnings

    from dem_core.errors import GrainlabWarning

    with warnings.catch_warnings():
        # the cases run at chosen steps per contact on purpose; the table says how many
        warnings.simplefilter("ignore", GrainlabWarning)
        return _run_verification(courant, quick, out)


def _run_verification(courant, quick, out) -> bool:
    C = _courant(courant)
    energy_c = ENERGY_COURANTS if courant is None else (C, 0.5 * C)
    t0 = time.perf_counter()
    print("grainlab verify: particle-level benchmarks (Chung & Ooi 2011, Granular Matter 13, "
          "Tests 1-4) and conservation checks", file=out)
    print(f"Courant number C = {C:g} (dt = C x Rayleigh time) for T1-T4, sliding, "
          f"rolling; momentum at C = {MOMENTUM_COURANT:g}; energy at C = {energy_c[0]:g} and {energy_c[1]:g}" + ("  [quick]" if quick else ""),
          file=out)
    checks = []
    for mat in ("glass", "limestone"):
        checks += hertz_two_spheres(mat, C).checks
    for mat in ("al_alloy", "mg_alloy"):
        checks += hertz_sphere_wall(mat, C).checks
    factors = (1.0,) if quick else T3_SPEED_FACTORS
    for mat in ("al_oxide", "cast_iron"):
        for f in factors:
            for e in T3_RESTITUTIONS:
                checks += restitution(mat, e, T3_SPEED * f, C).checks
    for angle in (T4_QUICK_ANGLES if quick else T4_ANGLES):
        checks += oblique_impact(angle, C).checks
    checks += momentum_conservation().checks
    er = energy_conservation(energy_c, steps=20_000 if quick else 100_000)
    checks += er.checks
    checks += sliding_friction(C).checks
    checks += rolling_friction(C).checks
    conv = ledger_convergence(phases=LEDGER_QUICK_PHASES if quick else LEDGER_PHASES)
    checks += order_checks(conv)
    print_table(checks, out)
    print("steps/contact: time steps within the contact of the case, or, for the many-sphere cases, "
          "the fewest any impact had (the shortest Hertz contact at the fastest approach); the "
          f"production minimum is {MIN_STEPS_PER_CONTACT:g}, the conservation cases run coarser on "
          "purpose", file=out)
    n_fail = sum(not c.passed for c in checks)
    print(f"\n{len(checks) - n_fail}/{len(checks)} checks passed in {time.perf_counter() - t0:.1f} s"
          f"; energy error RMS {er.error_rms[0]:.3g} (C={er.courants[0]:g}) and "
          f"{er.error_rms[1]:.3g} (C={er.courants[1]:g}) over {er.steps[0]} / {er.steps[1]} steps",
          file=out)
    print("\nconvergence of the rebound and of every ledger term of oblique impacts against an "
          "independent integration (impact_reference; Al-oxide R = 2.5 mm at 3.9 m/s, e = 0.5; RMS "
          f"error over {len(conv[0]['phase_errors'][0])} touch phases; rebound: relative, ledger: over "
          "the impact energy):", file=out)
    print_convergence(conv, out)
    if n_fail:
        print(f"verification FAILED: {n_fail} check(s) out of tolerance", file=out)
    return n_fail == 0
