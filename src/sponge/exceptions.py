"""Errors raised by sponge. Every message says what was wrong and how to fix it."""


class SpongeError(Exception):
    """Base class of every error sponge raises on purpose."""


class InputError(SpongeError):
    """The user gave something sponge cannot use (a bad mesh, index, number or option)."""


class SimulationError(SpongeError):
    """The physics could not be set up for the requested press."""
