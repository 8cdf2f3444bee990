"""taichi_shear: where slowly sheared granular layers localise their strain.

The fluctuating-band model (Unger, Toeroek et al.; Shaebani, Toeroek et al., "Gravity governs
shear localization in confined dense granular flows") on an (r, h) lattice, many replicas at once
in Taichi, plus the fluctuation-free continuum band as an exact reference.
"""
__version__ = "0.1.0"

from .model.case import Case
from .model.narrow.band import NarrowBand, narrow_band, open_threshold
from .model.observables import Estimate
from .model.simulate import Result, simulate
from . import predict  # callable: taichi_shear.predict(...) answers from the fitted laws

__all__ = ["Case", "simulate", "Result", "Estimate", "narrow_band", "open_threshold", "NarrowBand",
           "predict"]
