"""Test tolerances, defined once (as jax-md and stumpy do).

Every tolerance an assert uses is named here, grouped by what it bounds; a test file imports
the ones it needs. Numbers that are not tolerances (inputs, counts, expected values, the
trigger values of the warnings and stops under test) stay in the tests.
"""

# ---------------------------------------------------------------- the verification suite's
# (mirrored in lab/verification/common.py, whose TOL_* must equal these)
HERTZ = 5e-3            # Hertz peak overlap, force and duration at the verification Courant number
RESTITUTION = 1e-2      # measured rebound restitution vs the requested e
OBLIQUE = 2e-2          # oblique impact vs rigid-body sliding and vs the solve_ivp oracle
ROUND_OFF = 1e-12       # relative, for conservation laws and identities that hold to round-off (a few
                        # ulp of the terms summed; also the relative slack of an exact bound)
CLOSURE_POUR = 1e-3     # closure residual / cumulative dissipation in the pour scene at C = 0.1
SLIDING_LEDGER = 1e-3   # booked sliding-friction work vs mu F_n x slip distance from the trajectory
ROLLING_STOP = 1e-2     # rolling-friction stop time vs I w0 / (mu_r m g)
ENERGY_DRIFT = 1e-2     # |dE|/E per 1e5 steps, undamped frictionless gas, C = 0.2 and 0.1
ENERGY_ORDER = 0.5      # |p - 2| for the observed order of the energy error in dt
ORACLE = 1e-7           # the oblique-impact oracle against its own limits and tolerance changes
LEDGER_ORDER = 1.9      # observed order in dt of every rebound quantity and ledger term of the oblique impacts
STEP_MEANS = 1e-5       # the kernel's series for the step means of delta^(1/4) and sqrt(delta) (< 2e-6 of
                        # the coefficient) against the reference's quadratures, relative to the largest value

# ---------------------------------------------------------------- round-off: floors and slacks
FLOOR = 1e-300          # absolute floor of a relative check, so that 0 == 0 passes (no tolerance of its own)
FEW_ULP = 1e-15         # relative: |w'| <= |w| up to the rounding of the two norms (eps = 2.2e-16)
MOMENTUM = 1e-13        # |dP| / sum m|v| of a 100-sphere gas without walls and gravity over 3000 steps:
                        # pairwise-opposite forces, so momentum holds to round-off
POSITION_ROUND_OFF = 1e-12  # absolute [m], positions of 1 mm spheres that agree to round-off (1e-9 R): a
                            # column that stays on its axis, two threads vs one, a checkpoint-seeded frame,
                            # the spheres of a generated shear box against its walls
FORCE_FLOOR = 1e-12     # absolute [N]: the Formula-5 sums of the shear box's wall forces, which pass zero
SUBSET_EDGE = 1e-15     # absolute [m]: x + R of a sphere against the subset box's edge (ulp of 0.06 m)
SPRING_RESIDUE_FLOOR = 1e-20  # absolute [J]: the booked spring residue, zero before a model switch
FRAME_TIME = 1e-12      # absolute [s]: a frame's time against the sample time it was written at
MONOTONE_SLACK = 1e-18  # absolute [J]: the fall allowed between samples of a cumulative wall dissipation
SHARE_SCALE_FLOOR = 1e-30  # [J]: the scale of a per-particle share check when the global term stays zero

# ---------------------------------------------------------------- one quantity along two paths
# (another summation order, another formula, a restart): round-off that grows with the steps
PERMUTATION = 1e-10     # forces and torques with the spheres' input order permuted, of sum |F| (same
                        # contacts summed in another order, over two passes with history)
ROTATION = 1e-9         # forces and torques of a rigidly rotated state vs the rotated ones, of sum |F| / N
                        # (the rotated positions and velocities are rounded)
TRANSLATION = 1e-6      # forces and torques of a state shifted by 0.4 m, of sum |F| / N: the shift costs
                        # the overlaps (~1e-5 m) about 1e-13 m of rounding
REBUILD_POSITION = 1e-9  # absolute [m], positions after 1000 steps with extra neighbour rebuilds: the
                         # summation order changes, collisions amplify the round-off
REBUILD_LEDGER = 1e-6   # sliding-friction dissipation of the same runs, relative
THREADS_FORCE = 1e-8    # forces after 800 steps on two threads vs one, relative (chunked summation)
THREADS_LEDGER = 1e-9   # every ledger term after 800 steps on two threads vs one, relative
SHARES = 1e-9           # per-particle shares summed over the particles vs the global ledger term (each
                        # accumulated on its own over every step), relative to the term
RECOMPUTED = 1e-9       # a value the run stored (a summary statistic, a sampled energy) vs the same value
                        # recomputed here from the dataset's stored arrays, relative
CARRIED_OVER = 1e-9     # a ledger value carried across a checkpoint restore (and a model switch), relative
BALANCE_RESIDUAL = 1e-9  # energy.balance's residual vs the one injected in the synthetic ledger, relative:
                         # rebuilt as W - dE - D from ~1e-3 J terms to find ~5e-8 J
BALANCE_RESIDUAL_J = 1e-15  # absolute [J], the same rebuilt residual series (and its difference to the
                            # stored closure_residual) on the synthetic ledger
RESIDUAL_FLOOR = 1e-18  # absolute [J]: floor of the relative BALANCE_RESIDUAL check
BALANCE_VS_SOLVER = 1e-9  # energy.balance's residual series vs the solver's closure_residual of a real
                          # run, relative to the energy exchanged
BALANCE_VS_SOLVER_RELATIVE = 1e-6  # its relative residual |R| / exchanged vs the solver's, relative (the
                                   # BALANCE_VS_SOLVER error over a residual of a small part of the scale)
STORED_DIFFERENCE = 1e-6  # the injected 1e-6 t disagreement of a stored residual, as balance reports it
DISSIPATION_DROP = 1e-3  # an injected 1e-5 J drop of a dissipation term, net of one sample's rise, as
                         # balance reports it
IMPULSE_MOMENTUM = 1e-9  # the walls' x-impulse vs the particles' x-momentum change, of the total |impulse|:
                         # each accumulated over every step
SMALL_DIFFERENCE = 1e-9  # a small change of two values (1e-4 from -1.1e-3 and -1e-3), relative: the
                         # subtraction loses the digits they share
FORMULA5_SUM = 1e-9     # the plotted Formula-5 terms summed vs the plotted total (signed terms that cancel)
COULOMB_CAP = 1e-9      # |F_t| vs mu F_el, F_el recomputed here from the recorded overlap (another formula)
STEPS_SLACK = 1e-9      # steps per contact vs the minimum that courant = "auto" sets dt from (its rounding)
SLIP_WORK = 1e-9        # Mindlin slip work vs mean force x (|trial| - cap) / kt: the difference cancels digits
ANTIPARALLEL = 1e-9     # 1 + cos(F, v) of the regularised Coulomb force: a cosine near -1 keeps half its digits
DROPPED_SPRING = 1e-14  # |f x n| / |f| of a spring the rotation may drop as lying along the new normal (the
                        # kernel drops it below 1e-15; the test's cross product adds its rounding)

# ---------------------------------------------------------------- numerical methods and printed digits
FINITE_DIFFERENCE = 1e-8  # a central difference (step 1e-6 of the overlap) vs the analytic derivative
INVERSE = 1e-8          # damping_from_restitution (a root search) back to the damping it was given
QUADRATURE = 1e-13      # epsrel of the independent quadratures (scipy quad) the kernels are tested against
DASHPOT_MEAN = 2e-6     # the kernel's mean of delta^(1/4) over the kick interval vs the quadrature (its
                        # series near the touch is exact to 1e-6 of the coefficient)
MINDLIN_MEAN = 3e-6     # the kernel's mean of sqrt(R delta) over the step vs the quadrature (its series)
ORACLE_RIGID = 1e-4     # the oracle at 60 degrees vs rigid-body sliding: the cap acts on the elastic force,
                        # the impulse on the total, which differ by the small e = 0.98 dashpot
PUBLISHED = 1e-3        # a closed form vs a published figure, to the 3-4 digits it is printed with
REPORT_TABLE = 1e-3     # a number read back from a report table, printed to 4 significant digits
REPORT_PERCENT = 0.05   # absolute [%]: a percentage read back from a report table, printed to 0.1 %
CSV_DIGITS = 1e-6       # a value written to a CSV with 9 significant digits and read back
DILATION_ANGLE = 1e-9   # absolute [deg]: the dilation angle from the slope of the synthetic linear curve
PRINCIPAL_ANGLE = 1e-12  # absolute [rad]: the fabric tensor's principal direction of a cubic lattice

# ---------------------------------------------------------------- physical accuracy of short runs
HERTZ_COARSE = 1e-2     # Hertz peak overlap at C = 0.2 (HERTZ holds at the verification C = 0.05)
REBOUND_SPEED = 1e-3    # undamped frictionless rebound speed vs the impact speed at C = 0.2
COLUMN_LOAD = 1e-3      # each contact of a 50-sphere column at rest vs the weight above it (0.1 %)
OVERLAP_RELEASE = 1e-2  # kinetic energy of two spheres pushed apart vs the elastic energy of their 2 %
                        # overlap: the integrator's accuracy at C = 0.2
HARD_CLOSURE = 1e-2     # closure residual, relative to the energy scale, of the hard cases at C = 0.2
CLOSURE_COURANT_ONE = 0.2  # shear closure / boundary work at C = 1 under 1 MPa: only bounded (the run's
                           # own warnings say when its numbers are not to be trusted)
APPROACH_SPEED = 1e-2   # the largest approach speed the contact pass measures vs the launch speed
LEDGER_COARSE = 1e-3    # a ledger term at C = 0.1 (~50 steps per contact) vs solve_ivp, of the impact
                        # energy (measured: at most 2.7e-4)
REBOUND_COARSE = 5e-3   # e_n, e_t and R w' at C = 0.1 vs solve_ivp, relative (measured: 1.8e-3)
FINEST_PAIR_ORDER = 1.8  # the order of the finest pair of Courant numbers (measured 1.98-2.32)
CLOSURE_ORDER = 1.5     # observed order in dt of the closure residual (2 expected): gas and pour
CLOSURE_GAS = 3e-3      # closure residual, relative, of a 200-sphere gas after 0.02 s at C = 0.1 and 0.05
CLOSURE_IMPACTS = 1e-4  # closure residual, relative, after an oblique pair and a wall impact at C = 0.05
CLOSURE_ROLL = 1e-3     # |R| / dissipation of a sphere sliding into rolling at C = 0.2, each law
CLOSURE_PLATES = 1e-9   # closure residual, relative, of two spheres sliding into rolling on two plates,
                        # C = 0.1
WALL_FRICTION_PAPER = 5e-3  # friction booked on a plate vs m v0^2 / 7, the paper's law (Coulomb's kinetic
                            # friction exactly), C = 0.1
WALL_FRICTION_MINDLIN = 2e-2  # the same for Mindlin, whose spring stores and returns a little of it (the
                              # elastic slip before sliding)
ROLLING_INCLINE = 1e-3  # absolute: v / (5/7 g sin(theta) t) - 1 of a sphere rolling down a 20 degree incline
FIRST_ORDER = 0.05      # a ratio of 2 for dt / 2, for a single sphere (no chaos); of 1 for what does not
                        # depend on dt
MINDLIN_SLIP_RATIO = 0.25  # rms elastic slip at C = 0.2 over that at C = 0.1, vs 1 (set by the stiffness,
                           # not by dt; an rms over 200 steps of an oscillation)
STATIC_NORMAL_SPEED = 1e-9  # normal speed of a sliding sphere that stays at its static overlap, of the
                            # sliding speed

# ---------------------------------------------------------------- shear boxes
# The servo holds sigma_n on target between the sample's rearrangements (median deviation
# 0.05-0.24 % in 22 runs of the SMALL box: seeds 1-7, main and checkpoint-seeded runs, on two
# kernels that differ only in rounding); a rearrangement drops the stress before the servo
# catches it, by an amount that is one event's: p95 0.25-3.3 %, worst sample 0.6-14 % over
# those runs (the same seed moved from 3.4 % to 5.3 % between the two kernels). The bounds
# hold the median tightly and the events loosely.
SERVO_MEDIAN, SERVO_P95, SERVO_MAX = 0.005, 0.04, 0.2
# Quasi-static: the two halves carry the same shear force within 2 % of the peak at 95 % of the
# samples, and rarely differ by more than 5 % (single rearrangements of the 400-sphere box are
# real momentum changes, one event's size: worst samples 1.7-16 %, 0-3 of 197 samples above 5 %)
FORMULA5_P95 = 0.02     # |F_st - F_sb| / peak at 95 % of the shear samples
FORMULA5_EVENT = 0.05   # |F_st - F_sb| / peak above which a sample counts as an event
FORMULA5_EVENTS = 0.02  # the share of the shear samples that may be events
MOMENTUM_RATE = 0.02    # mean of the sampled F_st - F_sb vs the mean x-momentum rate, of the peak force
INERTIAL_NUMBER = 6e-4  # largest inertial number of the SMALL box, whose protocol asks for 5e-4
SHEAR_CLOSURE = 5e-3    # shear-phase closure / boundary work of the SMALL box at C = 0.25
TINY_SHEAR_CLOSURE = 1e-3  # shear-phase closure / boundary work of the TINY box at C = 0.5 and 0.25
TINY_CLOSURE = 1e-3     # closure_residual_max_relative of the sweep's TINY cases at C = 0.3 and 0.25
SHEAR_START_WORK = 0.05  # boundary work at the first u of a combined sweep vs at the last (counted from
                         # the start of shearing, so about zero there)
RESIDUAL_STRESS = 0.02  # residual shear stress (the mean over the curve's tail) vs the synthetic curve's
                        # plateau, which its exponential decay approaches from above

# ---------------------------------------------------------------- sampled gradings (20 000 grains)
GRADING = 5e-3          # a diameter read off the sample's grading curve vs the table it was drawn from
GRADING_RATIO = 1e-2    # Cu = D60 / D10 of the sample vs the table's (two such diameters)
GRADING_PERCENT = 1.0   # absolute [% passing]: the sample's mass grading vs the table

# ---------------------------------------------------------------- the CUDA path (simulator)
# The CUDA path against the CPU path on the same state: the same leaf arithmetic, with the sums
# of the ledger, the samples and the wall loads in another order (and the simulator's kernel
# bodies interpreted, without fused multiply-adds), so they agree to round-off amplified by a
# few tens of steps of a granular flow (measured: 1e-14 after 40 steps of a 200-sphere pour)
CUDA_AGREEMENT = 1e-9   # relative: energies, closure residual, Chung & Ooi measurements
