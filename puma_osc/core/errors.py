"""The package's exception hierarchy: one base type, a few specific ones.

The checks that raise them (finite numbers, shapes, ranges) are ``puma_osc.core.checks``.
"""


class PumaOscError(Exception):
    """Base of every error raised by puma_osc on purpose."""


class InvalidInputError(PumaOscError, ValueError):
    """An input has the wrong shape, is not finite or is outside its allowed range."""


class SingularConfigurationError(PumaOscError):
    """The task Jacobian is (nearly) singular: the operational-space model is not defined.

    Attributes:
        condition_number: cond(J) at the configuration (inf when J is exactly singular).
    """

    def __init__(self, message: str, condition_number: float):
        super().__init__(message)
        self.condition_number = condition_number


class ConfigError(PumaOscError, ValueError):
    """A gain, limit or parameter set is not valid."""
