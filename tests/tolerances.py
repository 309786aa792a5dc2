"""Test tolerances, defined once (as jax-md and stumpy do)."""
HERTZ = 5e-3            # Hertz peak overlap, force and duration at the verification Courant number
RESTITUTION = 1e-2      # measured rebound restitution vs the requested e
OBLIQUE = 2e-2          # oblique impact vs rigid-body sliding and vs the solve_ivp oracle
ROUND_OFF = 1e-12       # relative, for conservation laws that hold to round-off
CLOSURE_POUR = 1e-3     # closure residual / cumulative dissipation in the pour scene at C = 0.1
SLIDING_LEDGER = 1e-3   # booked sliding-friction work vs mu F_n x slip distance from the trajectory
ROLLING_STOP = 1e-2     # rolling-friction stop time vs I w0 / (mu_r m g)
ENERGY_DRIFT = 1e-2     # |dE|/E per 1e5 steps, undamped frictionless gas, C = 0.2 and 0.1
ENERGY_ORDER = 0.5      # |p - 2| for the observed order of the energy error in dt
ORACLE = 1e-7           # the oblique-impact oracle against its own limits and tolerance changes
LEDGER_ORDER = 1.9      # observed order in dt of every rebound quantity and ledger term of the oblique impacts
STEP_MEANS = 1e-5       # the kernel's series for the step means of delta^(1/4) and sqrt(delta) (< 2e-6 of
                        # the coefficient) against the reference's quadratures, relative to the largest value
