"""Exceptions with messages that name the field, the step or the particle."""


class GrainlabError(Exception):
    """Base class of every error grainlab raises on purpose."""


class SceneError(GrainlabError, ValueError):
    """A scene description is invalid; the message names the field."""


class SimulationError(GrainlabError, RuntimeError):
    """A run stopped: the watchdog saw a runaway or a NaN; the message names step and particle.

    ``step`` and ``particles`` (original particle ids) are attributes, and the dataset written so
    far stays readable.
    """

    def __init__(self, message, step=None, particles=()):
        super().__init__(message)
        self.step = step
        self.particles = tuple(particles)


class DatasetError(GrainlabError, ValueError):
    """A file given as a grainlab dataset is missing, not NetCDF, damaged, or not grainlab's;
    the message names the file and what is wrong with it."""


class OutputError(GrainlabError, OSError):
    """A dataset or report could not be written (disk full, permissions, a path that cannot be
    a file); the message names the file and the cause, and what was written before is kept."""


class UsageError(GrainlabError, ValueError):
    """A command-line value is out of range (a frame, a count, a resolution); the message
    names the option, the value and what is allowed."""


class GrainlabWarning(UserWarning):
    """A run goes on but one of its numbers cannot be trusted as it stands (too few steps per
    contact, energy created); the message says what and what to change. ``Simulation.warnings``
    keeps every one a run gave, and datasets store them."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, ``timeout``, a batch scheduler's stop) turned into an interrupt, so a
    run stops as it does on Ctrl-C: the dataset is closed with ``run_status`` saying so."""

    verb = "terminated (SIGTERM)"
