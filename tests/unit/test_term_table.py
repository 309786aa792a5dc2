"""The ledger's term table (``dem_core/ledger.py``) is the only place a term's name is written:
the solver's kernel columns, ``Simulation.energies()``, the dataset variables and the analysis
all derive from it. A term name written as a string anywhere else in the project's code (not
its docstrings) fails here."""
import ast
import pathlib

import numpy as np

from dem_core import ledger
from dem_core.contact import columns as kernel
from dem_core import integrate
from paths import REPO

ROOT = REPO
PACKAGES = ("dem_core", "energy", "postprocess", "grainlab", "lab")
PREFIXES = ("", "energy_", "wall_", "particle_")


def term_literals(source: str) -> list:
    """(line, text) of every string constant of ``source`` that is a ledger term's name or a
    dataset variable made of one (energy_, wall_, particle_ + name); docstrings excluded."""
    tree = ast.parse(source)
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    names = {p + t for t in ledger.TERMS for p in PREFIXES}
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and id(node) not in docstrings and node.value in names]


def test_no_term_name_is_written_outside_the_table():
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")) if (ROOT / package).is_dir() else []:
            if path == ROOT / "dem_core" / "ledger.py":
                continue
            for line, text in term_literals(path.read_text()):
                found.append(f"{path.relative_to(ROOT)}:{line}: {text!r}")
    assert not found, "ledger term names written outside dem_core/ledger.py:\n" + "\n".join(found)


def test_the_scanner_finds_what_it_looks_for():
    # the test above would pass vacuously with a scanner that finds nothing
    code = ('"""dissipated_sliding_friction in a docstring is prose"""\n'
            'x = e["dissipated_sliding_friction"]\n'
            'y = ds["energy_work_boundary"]\n'
            'z = f"energy_{t}"\n')
    assert term_literals(code) == [(2, "dissipated_sliding_friction"), (3, "energy_work_boundary")]


def test_each_term_has_its_symbol_constant_and_one_kind():
    for term in ledger.TABLE:
        assert getattr(ledger, term.symbol.upper()) == term.name
        assert term.kind in ("state", "dissipation", "model", "work") and term.unit == "J"
    assert len(set(ledger.TERMS)) == len(ledger.TERMS)
    assert set(ledger.STATE + ledger.DISSIPATION + ledger.MODEL + ledger.WORK) == set(ledger.TERMS)


def test_the_kernel_columns_come_from_the_table():
    for name, col in ((ledger.D_N, kernel.L_NORMAL_DAMPING), (ledger.D_T, kernel.L_TANGENTIAL_DAMPING),
                      (ledger.D_F, kernel.L_FRICTION), (ledger.X_T, kernel.L_SEPARATION)):
        assert ledger.BY_NAME[name].source == ("ledger", col)
        assert ledger.WALL_DISSIPATION[col] == name
    assert ledger.BY_NAME[ledger.E_N].source == ("state", kernel.S_ELASTIC_NORMAL)
    assert ledger.BY_NAME[ledger.E_T].source == ("state", kernel.S_ELASTIC_TANGENTIAL)
    assert ledger.BY_NAME[ledger.E_KT].source == ("kin", integrate.K_EKT)
    assert ledger.PARTICLE_DISSIPATION[kernel.PP_FRICTION] == ledger.D_F
    assert ledger.PARTICLE_DISSIPATION[integrate.PP_ROLL] == ledger.D_R
    # the columns the contact pass and the closing kick write are all distinct
    assert len({kernel.S_ELASTIC_NORMAL, kernel.S_ELASTIC_TANGENTIAL, kernel.S_CONTACTS,
                kernel.S_WALL_CONTACTS, kernel.S_SLIDING, kernel.S_MAX_OVERLAP}) == kernel.N_STATE
    assert len({integrate.K_EKT, integrate.K_EKR, integrate.K_EPOT, integrate.K_ROLL,
                integrate.K_VMAX2, integrate.K_IMAX}) == integrate.N_KIN


def test_energies_and_the_dataset_carry_every_term():
    from dem_core import Simulation
    from dem_core.output import SCHEMA
    from dem_core.scenes.impacts import material

    glass = material("glass")
    sim = Simulation(position=np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.99e-3]]), radius=1e-3,
                     particle_material=glass.name, materials=[glass], threads=1)
    e = sim.energies()
    assert [k for k in e if k in ledger.TERMS] == list(ledger.TERMS)
    for t in ledger.TERMS:
        assert SCHEMA[ledger.variable(t)][1] == "J"
    for t in ledger.WALL_DISSIPATION:
        assert ledger.variable(t, "wall") in e and ledger.variable(t, "wall") in SCHEMA
