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


class GrainlabWarning(UserWarning):
    """A run goes on but one of its numbers cannot be trusted as it stands (too few steps per
    contact, energy created); the message says what and what to change. ``Simulation.warnings``
    keeps every one a run gave, and datasets store them."""
