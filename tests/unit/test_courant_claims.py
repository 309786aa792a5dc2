"""The paper's Courant-study claim (Mindlin independent of C, the Coulomb-only law dependent on
it) judged from hand-made curves whose differences are known."""
import numpy as np

from postprocess.paper import AGREES, COURANT_SAME, DIFFERS, courant_claims, courant_measures
from tolerances import ROUND_OFF, SMALL_DIFFERENCE

U = np.linspace(0.0, 1.0, 101)


def case(model, courant, scale=1.0, wiggle=0.0):
    ratio = scale * 0.6 * np.tanh(8 * U) + wiggle * np.sin(40 * U)
    return {"model": model, "courant": courant, "ratio": ratio, "ev": -0.001 * U,
            "peak": float(ratio.max()), "residual": float(ratio[-20:].mean()), "ev_final": -0.001 * scale}


def test_the_measures_are_the_relative_changes_between_the_coarsest_and_finest_c():
    m = courant_measures([case("mindlin", 0.1), case("mindlin", 1.0, scale=1.1), case("mindlin", 0.5)])
    x = m["mindlin"]
    assert (x["coarse"], x["fine"]) == (1.0, 0.1)
    np.testing.assert_allclose(x["peak_change"], 0.1, rtol=ROUND_OFF)
    np.testing.assert_allclose(x["residual_change"], 0.1, rtol=ROUND_OFF)
    # mean |0.1 * 0.6 tanh(8u)| over the grid, relative to the fine peak 0.6 tanh(8)
    want = np.mean(0.06 * np.tanh(8 * U)) / (0.6 * np.tanh(8.0))
    np.testing.assert_allclose(x["curve_change"], want, rtol=ROUND_OFF)
    np.testing.assert_allclose(x["ev_change"], 0.0001, rtol=SMALL_DIFFERENCE)


def test_mindlin_unmoved_and_coulomb_moved_agree_with_the_paper():
    cases = [case("mindlin", 0.1), case("mindlin", 1.0, wiggle=0.005),
             case("coulomb_paper", 0.1), case("coulomb_paper", 1.0, scale=1.2)]
    claims = courant_claims(cases)
    assert [c.verdict for c in claims] == [AGREES, AGREES]
    assert "mindlin" in claims[0].grainlab and "coulomb_paper" in claims[1].grainlab


def test_mindlin_moved_or_coulomb_unmoved_differ_from_the_paper():
    moved = 1.0 + 2 * COURANT_SAME
    cases = [case("mindlin", 0.1), case("mindlin", 1.0, scale=moved),
             case("coulomb_paper", 0.1), case("coulomb_paper", 1.0, scale=1.0 + 0.1 * COURANT_SAME)]
    assert [c.verdict for c in courant_claims(cases)] == [DIFFERS, DIFFERS]


def test_a_model_with_one_courant_number_gets_no_claim():
    assert courant_claims([case("mindlin", 0.1), case("coulomb_paper", 1.0)]) == []
