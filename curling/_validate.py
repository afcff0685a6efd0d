"""Argument checks shared by the public constructors (messages name the argument and value)."""
import math

import numpy as np


def real(name, value, owner, unit=None):
    """``value`` as a finite float, else TypeError/ValueError naming the argument.

    Parameters
    ----------
    name : str
        Argument name used in the message.
    value : number or astropy Quantity
    owner : str
        Who checks (e.g. ``"DPIE 'halo1'"``), used in the message.
    unit : str, optional
        An astropy unit name: a Quantity is converted to it (else rejected).
    """
    if unit is not None and hasattr(value, "unit"):
        from astropy import units as u
        try:
            value = value.to_value(getattr(u, unit))
        except u.UnitConversionError:
            raise ValueError(f"{owner}: {name} must be in {unit}-compatible units, "
                             f"got {value.unit}") from None
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise TypeError(f"{owner}: {name} must be a real number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{owner}: {name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{owner}: {name} must be finite, got {v}")
    return v
