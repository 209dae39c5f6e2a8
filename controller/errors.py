"""Errors raised for bad settings or bad states (one clear line each)."""


class ConfigError(ValueError):
    """A setting is invalid: wrong type, out of range, unknown key."""


class StateError(ValueError):
    """A measured or integrated state is unusable (NaN, speed near zero, ...)."""
