"""The step loop fuses the closing kick of one step with the opening kick of the next
(``integrate.closing_opening_kick``). That is pure speed: a run in one ``advance`` call must be
the run stepped one call per step (where every step closes on its own) bit for bit, and a
watchdog stop inside a call must hand back the state of the step it fired on."""
import numpy as np
import pytest

from dem_core import Material, Simulation, SimulationError
from test_solver import gas


@pytest.mark.parametrize("threads", [1, 2])
def test_one_call_equals_one_call_per_step_bit_for_bit(threads):
    # friction, rolling friction, damping, gravity and walls: every term of both kicks
    kw = dict(n=200, mu=0.3, e=0.6, mur=2e-5, gravity=-9.81, seed=4, threads=threads)
    fused, split = gas(**kw), gas(**kw)
    fused.advance(300)
    for _ in range(300):
        split.advance(1)
    assert fused.step == split.step == 300
    assert fused.rebuilds == split.rebuilds > 1       # steps that resume after a rebuild, too
    if threads > 1:
        # the chunks share particles, so the fused steps' partial reduction has work to do
        assert fused.K.span_hi[0] > fused.K.chunk_lo[1]
    a, b = fused.state_by_id(), split.state_by_id()
    for key in ("position", "velocity", "spin", "force", "dissipation"):
        assert np.array_equal(a[key], b[key]), key
    ea, eb = fused.energies(), split.energies()
    assert ea["dissipated_rolling_friction"] > 0 and ea["dissipated_sliding_friction"] > 0
    # every ledger term and state sum, bit for bit; the largest approach speed (and the steps
    # per contact that follow from it) is the largest since the last sample, and the stepped
    # run samples at every step
    differ = {k for k, v in ea.items() if np.isscalar(v) and v != eb[k]}
    assert differ <= {"max_approach_speed", "steps_per_contact"}
    assert fused.closure() == split.closure()


@pytest.mark.parametrize("threads", [1, 2])
def test_a_speed_stop_inside_a_call_hands_back_the_state_of_its_step(threads):
    hard = Material("hardglass", 2500.0, 7.0e10, 0.22)
    pos = [[-1.001e-3, 0, 0], [1.001e-3, 0, 0]]

    def runaway():
        # two threads: one sphere per chunk, and the pair's partner in the other chunk, so the
        # stop must first gather the forces the fused kick read from both chunks' accumulators
        return Simulation(position=pos, radius=1e-3, particle_material="hardglass", materials=[hard],
                          velocity=[[0.0, 0, 0], [-50.0, 0, 0]], gravity=(0, 0, -9.81), max_speed=10.0,
                          threads=threads)

    inside, alone = runaway(), runaway()
    with pytest.raises(SimulationError, match="velocity runaway at step 1 "):
        inside.advance(10)      # fires after a fused kick: the next opening half is undone
    with pytest.raises(SimulationError, match="velocity runaway at step 1 "):
        alone.advance(1)        # the call's last step: no fused kick
    for key in ("position", "velocity", "spin"):
        # undone arithmetically: within a rounding of each value
        assert np.allclose(getattr(inside.P, key), getattr(alone.P, key), rtol=1e-14, atol=1e-300), key


def test_partial_reduction_and_gather_equal_the_full_reduction_bit_for_bit():
    from dem_core.chunks import gather_owned, reduce_chunks, reduce_overlaps
    rng = np.random.default_rng(7)
    n, n_chunks = 400, 4
    lo = np.array([0, 90, 200, 310], np.int64)
    hi = np.array([90, 200, 310, 400], np.int64)
    # chunk 0 reaches past chunk 1 into chunk 2; chunk 2 reaches into chunk 3
    span = np.array([230, 215, 330, 400], np.int64)
    acc = [rng.normal(size=(n_chunks, n, 3)), rng.normal(size=(n_chunks, n, 3)), rng.normal(size=(n_chunks, n))]
    for c in range(n_chunks):       # outside its span a chunk's arrays are stale: make them loud
        for a in acc:
            a[c, :lo[c]] = np.nan
            a[c, span[c]:] = np.nan
    full = [a.copy() for a in acc]
    reduce_chunks(*full[:3], True, lo, span)
    part = [a.copy() for a in acc]
    reduce_overlaps(*part, True, lo, hi, span)
    for c in range(n_chunks):       # each chunk's own particles are complete in its own arrays
        for a, b in zip(part, full):
            assert np.array_equal(a[c, lo[c]:hi[c]], b[0, lo[c]:hi[c]])
    gather_owned(*part, True, lo, hi)
    for a, b in zip(part, full):
        assert np.array_equal(a[0], b[0])
