"""Test tolerances, defined once (as jax-md and stumpy do)."""
HERTZ = 5e-3            # Hertz peak overlap, force and duration at the verification Courant number
RESTITUTION = 1e-2      # measured rebound restitution vs the requested e
OBLIQUE = 2e-2          # oblique impact vs rigid-body sliding and vs the solve_ivp oracle
ROUND_OFF = 1e-12       # relative, for conservation laws that hold to round-off
CLOSURE_POUR = 1e-3     # closure residual / cumulative dissipation in the pour scene at C = 0.1
