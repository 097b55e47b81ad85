"""The project's own exceptions: every user mistake ends in one of these."""


class ToolchainError(Exception):
    """Base class: a problem in a plant, a config or a run, with a readable message."""


class ConfigError(ToolchainError):
    """A config file or a value passed in is invalid (names the file, key and reason)."""


class ModelError(ToolchainError):
    """A plant description cannot work (names the symbol or matrix entry and reason)."""


class SimulationError(ToolchainError):
    """A run went wrong; ``result`` holds the part of the run before the fault."""

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result
