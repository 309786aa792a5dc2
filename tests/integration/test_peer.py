"""``grainlab bench --peer liggghts``: the deck, the log parser, the physics check, and (when
LIGGGHTS is installed) a short run of both engines on the same state."""
import math
import os

import numpy as np
import pytest

from lab import bench
from lab import peer_liggghts as pl
from dem_core.contact.damping import damping_from_restitution
from dem_core.scenes.generate import lattice_pack
from tolerances import ROUND_OFF

LOG = """LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled 2022-01-26)
Memory usage per processor = 9.5014 Mbytes
    Step    Atoms         KinEng       contacts 
       0      300  2.7674106e-06            680 
     100      300  3.1526569e-06            672 
     200      300  3.0856519e-06            596 
Loop time of 0.5 on 2 procs for 200 steps with 300 atoms, finish time Thu Dec 17 2026

Pair  time (%) = 0.4 (80)
"""


def _state(n=300, seed=5):
    side, lid = 0.016, 0.012
    pos, rad = lattice_pack(n, bench.RADIUS, [0, 0, 0], [side, side, lid], seed=seed, gap=2e-6)
    rng = np.random.default_rng(seed)
    return {"name": "peer_smoke", "source": "test", "position": pos, "radius": np.full(len(pos), bench.RADIUS),
            "velocity": rng.normal(0.0, 0.05, (len(pos), 3)), "spin": rng.normal(0.0, 5.0, (len(pos), 3)),
            "box": (side, side, lid), "tiles": (1, 1)}


def test_the_deck_restitution_gives_grainlab_s_dashpot():
    dn = damping_from_restitution(bench.RESTITUTION)
    e_l = pl.liggghts_restitution(dn)
    beta = math.log(e_l) / math.sqrt(math.log(e_l) ** 2 + math.pi ** 2)
    # LIGGGHTS: gamma_n = 2 sqrt(5/6) |beta| sqrt(2 E* sqrt(R d) m*); grainlab: Dn sqrt(6 E* sqrt(R d) m*)
    assert 2.0 * math.sqrt(5.0 / 6.0) * abs(beta) * math.sqrt(2.0) == pytest.approx(dn * math.sqrt(6.0), rel=ROUND_OFF)
    assert pl.liggghts_restitution(0.0) == 1.0


def test_deck_holds_every_sphere_wall_and_law_value(tmp_path):
    st = _state()
    path = pl.write_deck(st, str(tmp_path), steps=400, thermo_every=100)
    deck = open(path).read()
    data = open(tmp_path / "data.bench").read().split("\n")
    n = len(st["position"])
    assert f"{n} atoms" in data[2]
    atoms = [ln.split() for ln in data[data.index("Atoms") + 2: data.index("Atoms") + 2 + n]]
    assert np.allclose(np.array([a[4:7] for a in atoms], float), st["position"], rtol=0, atol=0)
    assert float(atoms[0][2]) == 2 * bench.RADIUS and float(atoms[0][3]) == bench.DENSITY
    assert deck.count("wall/gran") == 6 and "tangential_damping off" in deck
    assert f"youngsModulus peratomtype {2 * bench.SHEAR_MODULUS * (1 + bench.POISSON):.10g}" in deck
    assert f"coefficientFriction peratomtypepair 1 {bench.FRICTION:.10g}" in deck
    assert f"timestep {bench.DT:.10g}" in deck and "run 400" in deck and "thermo 100" in deck
    assert f"neighbor {0.2 * bench.RADIUS:.10g} bin" in deck


def test_log_parser_and_physics_check():
    peer = pl.parse_log(LOG)
    assert peer["ranks"] == 2 and peer["steps"] == 200 and peer["atoms"] == 300
    assert peer["mps"] == pytest.approx(300 * 200 / 0.5)
    assert [r["contacts"] for r in peer["thermo"]] == [340, 336, 298]     # contact/atom counts each pair twice
    ours = {"thermo": [dict(r) for r in peer["thermo"]]}
    assert pl.compare_physics(peer, ours)["agree"]
    ours["thermo"][2]["kinetic_translational"] *= 1.0 + 2 * pl.KINETIC_TOLERANCE
    bad = pl.compare_physics(peer, ours)
    assert not bad["agree"] and bad["worst_kinetic_rel"] == pytest.approx(2 * pl.KINETIC_TOLERANCE)
    ours = {"thermo": [dict(r) for r in peer["thermo"]]}
    ours["thermo"][1]["contacts"] += 0.05 * 336 + 2 * 336 ** 0.5 + 1      # beyond 5 % plus counting noise
    assert not pl.compare_physics(peer, ours)["agree"]
    with pytest.raises(RuntimeError, match="Loop time"):
        pl.parse_log("ERROR: something")


def test_without_liggghts_it_says_how_to_get_it_and_times_grainlab(tmp_path, monkeypatch):
    monkeypatch.setattr(pl, "liggghts_binary", lambda: None)
    said = []
    out = pl.run_peer(_state(n=60), str(tmp_path / "deck"), steps=40, rounds=1, threads=(1,), ledger=("on",),
                      log=said.append)
    assert any("apt-get install liggghts" in s for s in said)
    assert [r["engine"] for r in out["runs"]] == ["grainlab"] and out["agree"] is None
    assert "LIGGGHTS was not run" in pl.render_markdown(out, "grainlab bench --peer liggghts")


@pytest.mark.skipif(pl.liggghts_binary() is None, reason="LIGGGHTS is not installed")
def test_both_engines_agree_on_a_short_run(tmp_path):
    out = pl.run_peer(_state(), str(tmp_path / "deck"), steps=2000, rounds=1, threads=(1,), ledger=("on",),
                      log=lambda s: None)
    assert {r["engine"] for r in out["runs"]} == {"liggghts", "grainlab"}
    check = out["physics"][0]
    assert check["rows"] and check["agree"], check
    assert any(r["contacts_liggghts"] > 50 for r in check["rows"])        # the run had contacts to compare
    text = pl.render_markdown(out, "grainlab bench --peer liggghts")
    assert "grainlab / LIGGGHTS" in text and "| yes |" in text
    assert os.path.exists(tmp_path / "deck" / "in.bench")
