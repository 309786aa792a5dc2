"""The work increments a contact law can make (``interaction.increment_terms``): the contact
pass books only those into the per-particle and per-wall shares, so every term it leaves out
must be exactly 0.0 on every step of that law, whatever the contact does.

Each law is driven through a few steps of a contact with random geometry and motion (loading,
sliding, unloading) by its own ``interact`` and ``increments`` (their Python bodies, which call
the compiled leaf laws), the previous step's values fed back as the contact pass does.
"""
import itertools

import numpy as np
import pytest

from dem_core.contact.interaction import _make_interaction, increment_terms
from dem_core.contact.tangential import TANGENTIAL_LAWS

CHOICES = [(law, damping, tdamp, in_cap)
           for law, damping, tdamp, in_cap in itertools.product(sorted(TANGENTIAL_LAWS), (False, True),
                                                                 (False, True), (False, True))
           if damping or (not tdamp and in_cap)]


def _drive(tangential, damping, tdamp, in_cap, rng, steps=6):
    """The increments (normal damping, tangential damping, friction) of ``steps`` steps of one
    contact, and whether any tangential force acted."""
    interact, increments = (f.py_func for f in _make_interaction(tangential, damping, tdamp, in_cap))
    r_eff, m_eff, e_eff, g_eff = 5e-4, 1.6e-5, 1.1e11, 4.3e10
    mu, dn, dtf = 0.3, 0.2, 0.2
    previous = dict(n=np.zeros(3), fdn=0.0, fd=np.zeros(3), share=0.0, spring=np.zeros(3))
    out = []
    for _ in range(steps):
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        overlap = rng.uniform(1e-7, 2e-6)
        ds = rng.normal(scale=3e-8, size=3)              # the step's relative displacement [m]
        vp = rng.normal(scale=0.3, size=3)               # predicted relative velocity [m/s]
        (fn, fdn, ftx, fty, ftz, fdx, fdy, fdz, nsx, nsy, nsz, _fn_el, slip_work, _sliding, share,
         _approach) = interact(*normal, overlap, r_eff, m_eff, e_eff, g_eff, mu, dn, dtf, *ds, *vp,
                               *previous["spring"])
        do = rng.normal(scale=3e-8, size=3)              # the displacement with the old normal
        d_nd, d_td, d_fr, _d_se = increments(*previous["n"], previous["fdn"], *previous["fd"],
                                             previous["share"], *previous["spring"], *do, *normal, fdn,
                                             fdx, fdy, fdz, share, nsx, nsy, nsz, *ds, slip_work)
        out.append((d_nd, d_td, d_fr))
        previous = dict(n=normal, fdn=fdn, fd=np.array([fdx, fdy, fdz]), share=share,
                        spring=np.array([nsx, nsy, nsz]))
    return np.array(out)


@pytest.mark.parametrize("tangential,damping,tdamp,in_cap", CHOICES)
def test_the_terms_a_law_leaves_out_are_exactly_zero(tangential, damping, tdamp, in_cap):
    terms = increment_terms(tangential, damping, tdamp, in_cap)
    rng = np.random.default_rng(7)
    made = np.concatenate([_drive(tangential, damping, tdamp, in_cap, rng) for _ in range(8)])
    for k, name in enumerate(("normal damping", "tangential damping", "friction")):
        if not terms[k]:
            assert np.all(made[:, k] == 0.0), f"{tangential}: {name} is booked as absent but was {made[:, k]}"


def test_the_papers_setting_books_normal_damping_and_friction_only():
    """The presets' setting (Mindlin, a normal dashpot, no tangential one) leaves the
    tangential-damping share out, and the two it keeps do occur."""
    assert increment_terms("mindlin", True, False, True) == (True, False, True)
    made = np.concatenate([_drive("mindlin", True, False, True, np.random.default_rng(3)) for _ in range(8)])
    assert np.any(made[:, 0] != 0.0) and np.any(made[:, 2] > 0.0)
    assert np.all(made[:, 1] == 0.0)
