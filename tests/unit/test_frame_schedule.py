"""The frame schedule of a phase (``runner.run_phase``): frames spread over the phase, plus a
frame at each requested fraction (the shear box's u = 2.5 mm, the paper's snapshot)."""
import pytest

from dem_core.runner import run_phase


class _Clock:
    """A stand-in simulation: advance() only counts steps (run_phase's schedule is all that is
    under test)."""

    dt = 1.0

    def __init__(self):
        self.step = 0
        self.time = 0.0
        self.recorded_at = []

    def advance(self, n, record=False):
        self.step += n
        self.time += n * self.dt
        if record:
            self.recorded_at.append(self.step)


class _Writer:
    def __init__(self, sim):
        self.sim = sim
        self.frames = []

    def sample(self, phase, extra):
        pass

    def frame(self, phase):
        self.frames.append(self.sim.step)


@pytest.mark.parametrize("fraction", [0.2, 0.4545, 0.61])
def test_a_frame_is_written_at_each_requested_fraction_of_the_phase(fraction):
    sim = _Clock()
    writer = _Writer(sim)
    run_phase(sim, writer, steps=1000, sample_every=10, frames=4, progress=False,
              frame_fractions=[fraction])
    evenly = [250, 500, 750, 1000]
    extra = sorted(set(writer.frames) - set(evenly))
    assert set(evenly) <= set(writer.frames)
    # the frame at the sample nearest the fraction (samples every 10 steps), unless it
    # coincides with one of the evenly spread frames
    nearest = 10 * round(fraction * 100)
    assert extra == ([] if nearest in evenly else [nearest])
    assert writer.frames == sim.recorded_at      # every frame has its contacts recorded


def test_no_fraction_gives_the_evenly_spread_frames_only():
    sim = _Clock()
    writer = _Writer(sim)
    run_phase(sim, writer, steps=1000, sample_every=10, frames=4, progress=False)
    assert writer.frames == [250, 500, 750, 1000]
