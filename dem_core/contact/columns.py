"""The column layout of the contact pass's arrays: the pair-parameter table, the named
history slots, the per-chunk ledger, state and diagnostic columns, the per-wall accumulator,
the per-particle dissipation shares and the per-contact record (the ledger's columns derived
from the term table, ``dem_core.ledger``).
"""
from __future__ import annotations



from .. import ledger as _ledger
from .tangential import (TANGENTIAL_LAWS)


#: the tangential laws a scene may name (``tangential.TANGENTIAL_LAWS``, one row each)
TANGENTIAL_MODELS = tuple(TANGENTIAL_LAWS)

# columns of the pair-parameter table table[m_a, m_b, :]
P_E, P_G, P_MU, P_MUR, P_DN, P_DT = range(6)
N_PARAM = 6

# per-contact history: named slots, laid out by ContactSpec.layout() (never raw offsets)
#   tangential_spring_force (3)  Mindlin spring, force on i            [N]    swap -1
#   tangential_spring_energy (1) stored spring work of the contact      [J]    swap +1
#   previous_normal (3)          unit normal of the previous step       [1]    swap -1
#   previous_normal_damping (1)  applied normal dashpot force (along n) [N]    swap +1
#   previous_tangential (3)      applied tangential dashpot / Coulomb   [N]    swap -1
#   previous_sliding (1)         friction share of the applied history-free force at the
#                                previous step (1 sliding / 0 below the cap; the paper's law with
#                                a dashpot outside the cap: the cap's share)  [1]    swap +1
HISTORY_SLOTS = {
    "tangential_spring_force": (3, -1.0), "tangential_spring_energy": (1, 1.0),
    "previous_normal": (3, -1.0), "previous_normal_damping": (1, 1.0),
    "previous_tangential": (3, -1.0), "previous_sliding": (1, 1.0),
}

# per-chunk cumulative ledger columns (contact-level dissipation)
# (derived from the term table: the column of each contact term in ledger.CONTACT_LEDGER)
L_NORMAL_DAMPING, L_TANGENTIAL_DAMPING, L_FRICTION, L_SEPARATION = (
    _ledger.column(t) for t in (_ledger.D_N, _ledger.D_T, _ledger.D_F, _ledger.X_T))
N_LEDGER = len(_ledger.CONTACT_LEDGER)
# per-chunk state columns (written on sample steps)
# (the elastic terms where the term table keeps them, then the contact counts and largest overlap)
S_ELASTIC_NORMAL, S_ELASTIC_TANGENTIAL = (_ledger.BY_NAME[t].source[1] for t in (_ledger.E_N, _ledger.E_T))
S_CONTACTS, S_WALL_CONTACTS, S_SLIDING, S_MAX_OVERLAP = 2, 3, 4, 5
N_STATE = 6
# per-chunk diagnostics: max overlap ratio and the pair that has it (each step), and the
# largest approach speed of any contact since the caller last reset it (a running maximum)
D_MAX_OVERLAP, D_I, D_J, D_APPROACH = range(4)
N_DIAG = 4
# per-wall accumulator columns: normal force (3), tangential force (3), stiffness, contacts,
# elastic load along the wall normal (the servo's control variable), and the step's ledger
# increments of the wall's contacts in the order of WALL_DISSIPATION (ledger.py): normal
# damping, tangential damping, sliding friction, spring work released at separation
W_FN, W_FT, W_K, W_NC, W_FEL, W_DISS = 0, 3, 6, 7, 8, 9
N_WALL_DISS = len(_ledger.WALL_DISSIPATION)
N_WALLACC = W_DISS + N_WALL_DISS
# per-particle dissipation shares (energy maps)
PP_NORMAL_DAMPING, PP_TANGENTIAL_DAMPING, PP_FRICTION, PP_ROLLING, PP_SEPARATION = (
    _ledger.PARTICLE_DISSIPATION.index(t) for t in (_ledger.D_N, _ledger.D_T, _ledger.D_F, _ledger.D_R,
                                                    _ledger.X_T))
N_PP = len(_ledger.PARTICLE_DISSIPATION)
# per-contact record columns (frames)
R_FN, R_FT, R_OVERLAP, R_SLIDING = 0, 1, 4, 5
N_REC = 6
