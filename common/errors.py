"""The one error hierarchy of tdpa-cloud (as h11: local versus remote, plus configuration and environment)."""


class TdpaError(Exception):
    """Base of every error this project raises on purpose."""


class RemoteError(TdpaError):
    """The peer sent bad data: an undecodable, malformed or inconsistent packet."""


class LocalError(TdpaError):
    """We were misused: an API called out of order or with impossible arguments."""


class ConfigError(TdpaError):
    """The configuration is wrong: unknown key, bad value, missing file."""


class EnvironmentFailure(TdpaError):
    """The machine let us down: a child process failed, a capability or package is missing, a port is taken."""
