"""The continuum band: the fluctuation-free path of least dissipation (no lattice, no kernels).

band (narrow_band: the band of one layer or of a layered stack, open_threshold), geodesic (the
Euler-Lagrange equation of the functional and the shots that solve it), layered (the band
through the interfaces of a layered stack).
"""
from .band import (NarrowBand, band_radius_at, narrow_band, open_threshold, uniform_height,
                   uniform_open_height)
from .band import __all__ as _band_all

__all__ = list(_band_all)
