"""The package's exception hierarchy: one base type, a few specific ones."""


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


def check_vector(name: str, value, size: int, unit: str = '') -> 'object':
    """Return ``value`` as a finite float vector of length ``size`` or raise InvalidInputError."""
    import numpy as np

    arr = value if type(value) is np.ndarray and value.dtype == np.float64 else \
        np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise InvalidInputError(
            f'{name}: expected {size} values{f" [{unit}]" if unit else ""}, got shape {arr.shape}')
    if not np.isfinite(arr).all():
        raise InvalidInputError(f'{name}: expected finite numbers, got {arr.tolist()}')
    return arr
