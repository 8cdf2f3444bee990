"""taichi_shear: where slowly sheared granular layers localise their strain.

The fluctuating-band model (Unger, Toeroek et al.; Shaebani, Toeroek et al., "Gravity governs
shear localization in confined dense granular flows") on an (r, h) lattice, many replicas at once
in Taichi, plus the fluctuation-free continuum band as an exact reference.
"""
__version__ = "0.1.0"

import importlib

from . import predict  # callable: taichi_shear.predict(...) answers from the fitted laws

__all__ = ["Case", "simulate", "Result", "Estimate", "narrow_band", "open_threshold", "NarrowBand",
           "predict"]

# The rest of the API is imported when first used (PEP 562), so that a command that needs none
# of it (taichi-shear predict, narrow's argument checks) does not pay for scipy's import.
_LAZY = {"Case": ".model.case", "NarrowBand": ".model.narrow.band",
         "narrow_band": ".model.narrow.band", "open_threshold": ".model.narrow.band",
         "Estimate": ".model.observables", "Result": ".model.simulate",
         "simulate": ".model.simulate"}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    try:   # a subpackage reached as an attribute (taichi_shear.model, ...), as before
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
