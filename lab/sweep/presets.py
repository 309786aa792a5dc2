"""The sweep presets: the paper's two parameter studies, each a scene, its varied keys and
values, the overrides always applied and those of the reduced size (``grainlab sweep
poly-friction``, ``grainlab sweep model-courant --reduced``)."""
from __future__ import annotations

from dem_core.errors import SceneError

#: Sweep presets: ``scene`` (a scene preset or file), ``vary`` [(key, [values])], ``zip``,
#: ``overrides`` (always applied), ``reduced`` (applied with ``reduced=True``), and a text.
#:
#: Reduced sizes keep the paper's materials, grading, stresses, friction values and shear
#: rate (inertial number); they shrink the sample and, in proportion, the box: the box side is
#: scaled by sqrt(N_reduced / N_paper) so the sample height (hence the deposition and the
#: column) stays the same, and the shear displacement stays 10 % of the box length.
PRESETS = {
    "poly-friction": {
        "scene": "poly-paper",
        # each friction prepares its own sample at that friction (zipped with the preparation
        # friction), as the paper's samples were made; no tangential dashpot; half the preset's
        # shear rate (inertial number 5e-4), so that the trend with mu is neither the reuse of a
        # sample made at mu = 0.1, nor a dashpot, nor inertia
        "vary": [("interactions.0.friction", ["0.1", "0.3", "0.5", "0.7", "0.9"]),
                 ("sample.preparation_friction", ["0.1", "0.3", "0.5", "0.7", "0.9"])],
        "zip": True,
        "overrides": ["interactions.0.tangential_damping=0.0", "protocol.max_inertial_number=5.0e-4"],
        # 9000 -> 3000 spheres: box 55 mm -> 55 x sqrt(3000/9000) = 31.8 mm (10.6 largest
        # bead diameters), shear displacement 3.18 mm (10 % of L, as the paper's 5.5 mm of 55 mm)
        "reduced": ["sample.count=3000", "shear_box.length=0.0318", "shear_box.width=0.0318",
                    "protocol.target_displacement=0.00318"],
        "description": "paper section 4.4, Fig. 12-16: inter-particle friction 0.1 to 0.9 on the "
                       "poly-disperse glass-bead sample (each friction its own prepared sample, no "
                       "tangential dashpot, inertial number 5e-4)",
    },
    "model-courant": {
        "scene": "mono-paper",
        # the paper's study as it ran it: Mindlin and its Coulomb-only law, C of its Formula 4
        "vary": [("model.tangential", ["mindlin", "coulomb_paper"]), ("simulation.courant", ["1.0", "0.1"])],
        "zip": False,
        "overrides": ['simulation.time_step_rule="paper"'],
        # 11700 -> 1000 spheres: box 60 mm -> 60 x sqrt(1000/11700) = 17.5 mm (8.8 diameters),
        # shear displacement 1.75 mm (10 % of L, as the paper's 6 mm of 60 mm). The size the
        # whole study fits in about two hours on 2 cores: the paper's C = 0.1 takes 5.6 million
        # steps here (at 2,000 spheres, 8 million steps of twice the work each: about 4 h a case)
        "reduced": ["sample.count=1000", "shear_box.length=0.01754", "shear_box.width=0.01754",
                    "protocol.target_displacement=0.001754"],
        "description": "paper sections 4.1-4.3: Mindlin-Deresiewicz and the paper's Coulomb-only law "
                       "at its C = 1.0 and 0.1 (Formula 4, simulation.time_step_rule = paper) on the "
                       "mono-disperse chrome-steel sample (one prepared sample: both are shear-phase "
                       "settings)",
    },
}


def preset(name: str, reduced: bool = False) -> dict:
    """A sweep preset: {scene, vary, zip, overrides} with the reduced overrides if asked."""
    if name not in PRESETS:
        raise SceneError(f"no sweep preset named {name!r}; presets: {sorted(PRESETS)}")
    p = PRESETS[name]
    return {"scene": p["scene"], "vary": [(k, list(v)) for k, v in p["vary"]], "zip": p["zip"],
            "overrides": list(p["overrides"]) + (list(p["reduced"]) if reduced else []),
            "description": p["description"], "preset": name, "reduced": bool(reduced)}
