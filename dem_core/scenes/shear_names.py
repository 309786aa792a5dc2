"""Names of the shear-box variables in a dataset (written by ``shear_box``, read by postprocess).

Every entry: name -> (dimensions after ``time``, units, long_name). Formula 5 of the paper, in
x-components of the forces the walls exert on the particles (docs/model.md section 8):
F_st = F_ntl - F_ntr - F_tt - F_ttf - F_ttr (upper half), F_sb = F_nbr - F_nbl + F_tb + F_tbf + F_tbr
(lower half). Each term is sign x (x-force of one wall piece on the particles), with the sign
chosen (+1 upper, -1 lower, times the formula's sign) so the term is the positive quantity the
paper names: F_ntl = Fx(upper_left), F_ntr = -Fx(upper_right), F_tt = -Fx(top), ...,
F_nbr = -Fx(lower_right), F_nbl = Fx(lower_left), F_tb = -Fx(bottom), ...
A wall piece is the wall together with its frame's rim flange (the upper-left wall carries
``rim_upper``, the lower-right wall ``rim_lower``): in the apparatus they are one piece of steel.
Each term is that piece's whole x-force, so contacts on edges and rims are included and the ten
terms add up to F_st and F_sb exactly; the label names the dominant component (normal for the
left and right walls, friction for the others), and the pure normal / tangential split of every
wall is in ``wall_force_normal`` and ``wall_force_tangential``.
"""
#: the shear displacement of the paper's energy snapshots (Fig. 9 and 14) [m]: the shear phase
#: writes a frame there, and the reports draw their maps from it
PAPER_SNAPSHOT_DISPLACEMENT = 2.5e-3

FORMULA5_UPPER = {  # term: (walls of the piece, sign in F_st); term = sign * Fx(piece)
    "F_ntl": (("upper_left", "rim_upper"), +1), "F_ntr": (("upper_right",), -1),
    "F_tt": (("top",), -1), "F_ttf": (("upper_front",), -1), "F_ttr": (("upper_rear",), -1),
}
FORMULA5_LOWER = {  # term: (walls of the piece, sign in F_sb); term = -sign * Fx(piece)
    "F_nbr": (("lower_right", "rim_lower"), +1), "F_nbl": (("lower_left",), -1),
    "F_tb": (("bottom",), +1), "F_tbf": (("lower_front",), +1), "F_tbr": (("lower_rear",), +1),
}

SHEAR_TIME = {
    "shear_displacement": ((), "m", "displacement u of the upper half since the start of shearing"),
    "shear_force_upper": ((), "N", "F_st: shear force from the equilibrium of the upper half (Formula 5)"),
    "shear_force_lower": ((), "N", "F_sb: shear force from the equilibrium of the lower half (Formula 5)"),
    "shear_stress": ((), "Pa", "tau = F_sb / A0, shear stress on the original cross-section"),
    "shear_stress_upper": ((), "Pa", "F_st / A0"),
    "shear_strain": ((), "1", "gamma = u / H0"),
    "normal_force": ((), "N", "normal force the particles exert on the top cap"),
    "normal_stress": ((), "Pa", "sigma_n = normal force on the cap / A0"),
    "stress_ratio": ((), "1", "tau / sigma_n"),
    "cap_displacement": ((), "m", "vertical displacement of the top cap since the start of shearing (up > 0)"),
    "vertical_strain": ((), "1", "epsilon_v = cap displacement / H0 (dilation > 0)"),
    "sample_height": ((), "m", "height of the sample: cap minus base"),
    "inertial_number": ((), "1", "I = gamma_dot d sqrt(rho / sigma_n)"),
    "momentum_rate_x": ((), "N", "d/dt of the particles' x-momentum (finite difference between samples)"),
    "escaped_particles": ((), "1", "number of particles outside the box"),
}
for _name in list(FORMULA5_UPPER) + list(FORMULA5_LOWER):
    SHEAR_TIME[f"formula5_{_name}"] = ((), "N", f"Formula 5 term {_name} (paper's sign convention)")

# global attributes a shear-box dataset carries
SHEAR_ATTRS = ("box_length", "box_width", "box_height", "shear_plane_height", "area_A0",
               "sample_height_H0", "normal_stress_target", "shear_speed", "target_displacement",
               "porosity", "coordination_number", "mean_diameter", "shear_start_time")
PHASES = ("deposition", "consolidation", "shear")
