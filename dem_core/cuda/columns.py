"""The column layout and launch sizes of the CUDA step's arrays (``step_kernels``)."""

# columns of a pair's result row (pres): force on i (3), n x F_t (3), rolling strength, and
# j's half of the step's dissipation (normal damping, tangential damping, friction, released)
PR_F, PR_Q, PR_S, PR_ND, PR_TD, PR_FR, PR_SEP = 0, 3, 6, 7, 8, 9, 10
N_PRES = 11
# per-particle diagnostics (pdiag): largest overlap ratio of i's contacts, its pair, the
# largest approach speed since the host last read it
G_OV, G_I, G_J, G_APP = 0, 1, 2, 3
N_PDIAG = 4
# the step's status word (fstat): largest squared displacement since the build, the walls'
# largest, the largest v^2 and overlap ratio of the step, the stop flag (1 overlap, 2 speed),
# the row overflow count of the last build
F_DISP2, F_WALL2, F_VMAX2, F_OVERLAP, F_STOP, F_OVERFLOW = range(6)
N_FSTAT = 8
#: threads per block of the per-particle kernels on a device, and on the simulator (which runs
#: every thread of a block as a Python thread: small blocks keep its scheduling cheap)
BLOCK = 128
SIMULATOR_BLOCK = 16
#: rows of the blocks' wall loads summed by one thread (the first of two passes)
SUM_ROWS = 64
