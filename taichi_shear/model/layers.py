"""Layered material: a stack of granular layers, each with its own density and strength.

A stack is listed from the bottom up; each layer has a thickness (in units of R, like
H_over_R), a density rho (relative to the reference density of P0 and lam) and a strength s
(the scale of the mean of P(mu_eff) there; the distribution's shape stays the case's, so a
grain's strength is mu = s(h) Q(u)). Every layer but the top one gives its thickness; the top
layer fills up to the case's H, so one stack serves a whole grid over H_over_R, and a case
whose H does not exceed the lower layers' total is refused.

Physics (what the band sees): the weight of a grain is r^2 q(h) Q(u) with the row factor
q(h) = p(h) s(h), and the pressure is lithostatic through the layers plus the lid,
p(h) = P_ext + int_h^H rho g dh': `physics.pressure` with the depth H - h replaced by the
density-weighted depth D(h) = int_h^H rho(h') dh' (same scaling, so both limits of lam stay
exact). p is continuous and kinks at a density interface; q jumps at a strength interface.

On the lattice a grain is of one material: the layer holding its centre h = j d. A centre
exactly on an interface (to 1e-9 R) belongs to the layer above, so a lower layer of thickness
t holds exactly t R/d rows (rows j d in [bottom, top)) and the top row always belongs to the
top layer.

Adjacent layers of the same density and strength are one layer: they are merged before
anything uses the stack, so a stack that repeats a layer is the merged stack exactly (the
same arrays, byte for byte), and a single layer of density 1 and strength 1 is no stack at
all (today's model, the same code path).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .physics import pressure_at_depth, pressure_line

__all__ = ["Layer", "LayersError", "LAYER_KEYS", "normalize_layers", "lower_thickness",
           "check_height", "Stack", "layers_to_json"]

#: The keys of one layer, in the order the YAML shows them.
LAYER_KEYS = ("thickness", "density", "strength")
#: An interface this close (in units of R) to a grain centre counts as through it.
_ON_INTERFACE = 1e-9


class LayersError(ValueError):
    """A bad `layers` value: `path` is the key path below `layers` ([1, "density"]), the
    message says what is allowed."""

    def __init__(self, path, message):
        super().__init__(message)
        self.path, self.message = list(path), message

    def one_line(self) -> str:
        where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in self.path)
        return f"layers{where}: {self.message}"


@dataclass(frozen=True)
class Layer:
    """One layer: thickness in units of R (None for the top layer: it fills up to H),
    density relative to the reference, strength scale of P(mu_eff)'s mean."""
    thickness: float | None
    density: float = 1.0
    strength: float = 1.0


def _positive(v, path, what="a finite number > 0"):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise LayersError(path, f"must be {what} (got {v!r})")
    return float(v)


def normalize_layers(value) -> tuple:
    """The stack as a tuple of Layer, adjacent identical layers merged; () for no stack.

    Args:
        value: None or () (no layers), or a non-empty list of mappings {thickness, density,
            strength} (or Layer), from the bottom up; the top layer has no thickness.
    Returns:
        tuple of Layer; () when the merged stack is one layer of density 1 and strength 1.
    Raises:
        LayersError: not a list, an unknown key, a number out of range, a thickness on the
            top layer or none on a lower one.
    """
    if value is None or (isinstance(value, tuple) and not value):
        return ()
    if not isinstance(value, (list, tuple)) or not value:
        raise LayersError([], "must be a non-empty list of layers from the bottom up, like "
                          "[{thickness: 0.3, density: 1, strength: 1}, {strength: 2}] "
                          f"(got {value!r})")
    n = len(value)
    layers = []
    for k, item in enumerate(value):
        if isinstance(item, Layer):
            item = {"thickness": item.thickness, "density": item.density,
                    "strength": item.strength}
        if not isinstance(item, dict):
            raise LayersError([k], f"must be a mapping with keys {', '.join(LAYER_KEYS)} "
                              f"(got {item!r})")
        for key in item:
            if key not in LAYER_KEYS:
                raise LayersError([k, key], f"unknown key; allowed: {', '.join(LAYER_KEYS)}")
        t = item.get("thickness")
        if k == n - 1:
            if t is not None:
                raise LayersError([k, "thickness"], "the top layer fills up to H_over_R: "
                                  f"leave its thickness out (got {t!r})")
        else:
            if t is None:
                raise LayersError([k, "thickness"], "required for every layer but the top one "
                                  "(a number > 0, in units of R)")
            t = _positive(t, [k, "thickness"], "a finite number > 0 (in units of R)")
        rho = _positive(item.get("density", 1.0), [k, "density"])
        s = _positive(item.get("strength", 1.0), [k, "strength"])
        layers.append(Layer(t, rho, s))
    merged = [layers[0]]
    for layer in layers[1:]:
        last = merged[-1]
        if (layer.density, layer.strength) == (last.density, last.strength):
            # one material: one layer (the top one stays without a thickness)
            t = None if layer.thickness is None else last.thickness + layer.thickness
            merged[-1] = Layer(t, last.density, last.strength)
        else:
            merged.append(layer)
    if len(merged) == 1 and (merged[0].density, merged[0].strength) == (1.0, 1.0):
        return ()
    return tuple(merged)


def lower_thickness(layers) -> float:
    """The total thickness of every layer below the top one (0 without layers)."""
    return float(sum(layer.thickness for layer in layers[:-1])) if layers else 0.0


def check_height(layers, H_over_R) -> str | None:
    """Why a case of this H cannot hold the stack (one line), or None when it can."""
    z = lower_thickness(layers)
    if layers and not H_over_R > z:
        return (f"the layers below the top one are {z:g} R thick together: every case needs "
                f"H_over_R > {z:g} (got H_over_R = {H_over_R:g})")
    return None


def layers_to_json(layers) -> list:
    return [{"thickness": layer.thickness, "density": layer.density,
             "strength": layer.strength} for layer in layers]


class Stack:
    """A stack of layers in a layer of height H: interfaces, pressure and strength.

    Args:
        layers: a normalized stack (normalize_layers), not empty.
        H_over_R: the height of the whole layer (the lattice's own H on a lattice).
        lam: g~/P~ in [0, inf].
    """

    def __init__(self, layers, H_over_R: float, lam: float):
        if not layers:
            raise ValueError("a Stack needs at least one layer")
        self.layers, self.H, self.lam = tuple(layers), float(H_over_R), float(lam)
        n = len(self.layers)
        #: heights of the interfaces (bottom of layer k + 1), increasing
        self.z = np.cumsum([layer.thickness for layer in self.layers[:-1]], dtype=np.float64)
        self.bottom = np.concatenate([[0.0], self.z])
        self.top = np.concatenate([self.z, [self.H]])
        self.rho = np.array([layer.density for layer in self.layers], dtype=np.float64)
        self.s = np.array([layer.strength for layer in self.layers], dtype=np.float64)
        # weighted depth at the top of each layer: the layers above it, down from H (a lower
        # layer reaching past H contributes nothing above H)
        span = np.maximum(np.minimum(self.top, self.H) - np.minimum(self.bottom, self.H), 0.0)
        above = self.rho * span
        self.D_top = np.array([float(np.sum(above[k + 1:])) for k in range(n)])
        # p = a D + b (physics.pressure_at_depth): its slope in D, for the band's p'/p
        self.a = pressure_line(lam)[0]

    def layer_of(self, h_over_R):
        """Index of the layer holding each height (an interface belongs to the layer above)."""
        h = np.asarray(h_over_R, dtype=np.float64)
        return np.searchsorted(self.z - _ON_INTERFACE, h, side="right")

    def weighted_depth(self, h_over_R, k=None):
        """D(h) = int_h^H rho dh' (in units of R); in layer k (default: the layer of h)."""
        h = np.asarray(h_over_R, dtype=np.float64)
        k = self.layer_of(h) if k is None else k
        top = np.minimum(self.top[k], self.H)
        return np.maximum(self.D_top[k] + self.rho[k] * (top - h), 0.0)

    def pressure(self, h_over_R, k=None):
        """p(h), scaled as physics.pressure (exact at lam = 0 and lam = inf)."""
        return pressure_at_depth(self.weighted_depth(h_over_R, k), self.lam)

    def strength(self, h_over_R):
        return self.s[self.layer_of(h_over_R)]

    def row_factor(self, h_over_R):
        """q(h) = p(h) s(h): what multiplies r^2 Q(u) in a grain's weight."""
        return self.pressure(h_over_R) * self.strength(h_over_R)
