"""What every figure of a run shares: reading the saved run, matching controls, drawing an
occurrence map or a profile, writing a PNG. Off-screen only (the Agg backend)."""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from ..results import NPZ_DAMAGE, load_case

#: Matching tolerance for the controls a figure asks for (H/R, g~, P~, lam).
TOL = 1e-9
DPI = 120

# Occurrence probabilities span ~1 near the split down to ~1/bands at the fringe of the zone:
# a square-root scale shows the fringe without saturating the core.
_OCC_GAMMA = 0.5
OCC_CMAP = "magma"
OCC_LABEL = "occurrence probability"


@functools.cache
def pyplot():
    """matplotlib.pyplot on the Agg backend, imported on the first drawing: choosing a
    figure's cases (all that `validate` asks of the renders) needs none of matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot

    return matplotlib.pyplot


def halo() -> list:
    """A white halo: keeps a thin line readable on any colour of a map."""
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=3.5, foreground="w")]


def lam_value(lam) -> float:
    """lam as saved (float or "inf") -> float (math.inf for a free surface)."""
    if isinstance(lam, str):
        if lam.strip().lower() in ("inf", "+inf", "infinity"):
            return math.inf
        raise ValueError(f"lam must be a number or 'inf' (got {lam!r})")
    return float(lam)


def same_value(a, b) -> bool:
    if a is None or b is None:
        return False
    a, b = float(a), float(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= TOL


def fmt(x) -> str:
    if x is None:
        return "—"
    x = float(x)
    return "∞" if math.isinf(x) else f"{x:g}"


def load_cases(run_dir: Path, unreadable: dict | None = None) -> list:
    """[(stem, arrays)] of every saved case, in file-name order.

    Args:
        unreadable: if given, a case file that cannot be read is left out and recorded here
            ({path: one-line reason}) instead of raising.
    """
    out = []
    for p in sorted((run_dir / "cases").glob("*.npz")):
        try:
            out.append((p.stem, load_case(p)))
        except NPZ_DAMAGE as err:       # a damaged file names itself
            if unreadable is None:
                raise ValueError(f"{p}: cannot be read ({type(err).__name__})") from None
            unreadable[str(p)] = f"cannot be read ({type(err).__name__})"
    return out


def estimate_of(obs):
    """(value, stderr) of a summary observable; NaN where it is null."""
    if obs is None:
        return math.nan, math.nan
    if isinstance(obs, dict):
        v = obs.get("value")
        e = obs.get("stderr")
        return (math.nan if v is None else float(v)), (math.nan if e is None else float(e))
    return float(obs), math.nan


#: The continuum narrow bands this process has solved or been given: {narrow_key: (n, 2)
#: profile (r/R, h/R), or None where the controls have no continuum band}.
NARROW: dict = {}


def narrow_key(meta: dict) -> tuple:
    """What a case's narrow band depends on, (H/R, lam, layers), from its meta (or from a
    Case's to_json(): the same keys)."""
    return float(meta["H_over_R"]), lam_value(meta["lam"]), layers_of(meta)


def narrow_profile(key: tuple):
    """The narrow band's profile for narrow_key `key` (None: no continuum band for these
    controls), solved once per process (a few tenths of a second each: scipy's shooting)."""
    if key not in NARROW:
        from ..model.narrow.band import narrow_band   # scipy: only for a figure that draws it

        H_over_R, lam, layers = key
        try:
            NARROW[key] = narrow_band(H_over_R, lam, [dict(layer) for layer in layers]).profile
        except (ValueError, RuntimeError):
            NARROW[key] = None
    return NARROW[key]


def layers_of(meta: dict) -> tuple:
    """A case's stack as saved in its meta (hashable; () without layers)."""
    return tuple(tuple(sorted(layer.items())) for layer in meta.get("layers") or ())


def interface_heights(meta: dict) -> list:
    """h/R of the interfaces between a case's layers, bottom up (none without layers)."""
    z, out = 0.0, []
    for layer in (meta.get("layers") or ())[:-1]:
        z += float(layer["thickness"])
        out.append(z)
    return out


def draw_interfaces(ax, meta: dict, label=True):
    """The interfaces between layers as thin dashed lines (a mid grey reads on the dark map
    and on a white panel alike, and hides no grain row)."""
    for k, z in enumerate(interface_heights(meta)):
        ax.axhline(z, color="0.6", lw=0.7, ls=(0, (4, 2)),
                   label="layer interface" if label and k == 0 else None)


def layers_text(meta: dict) -> str:
    """The stack in a few words, bottom up ("" without layers)."""
    parts = []
    for layer in meta.get("layers") or ():
        t = "up to H" if layer["thickness"] is None else f"{layer['thickness']:g} R"
        parts.append(f"{t}: ρ {layer['density']:g}, s {layer['strength']:g}")
    return ("layers (bottom up) " + " | ".join(parts)) if parts else ""


def case_label(meta: dict) -> str:
    lam = lam_value(meta["lam"])
    parts = [f"H/R = {meta['H_over_R']:g}"]
    if meta.get("g") is not None:
        parts.append(rf"$\tilde g$ = {meta['g']:g}")
    if meta.get("P") is not None:
        parts.append(rf"$\tilde P$ = {meta['P']:g}")
    parts.append(f"λ = {fmt(lam)}")
    parts.append(f"R/d = {meta['R_over_d']}")
    parts.append(f"{meta['bands']} bands × {meta['replicas']} replicas")
    stack = layers_text(meta)
    return ", ".join(parts) + (f"\n{stack}" if stack else "")


def mirror(occ: np.ndarray):
    """(n_r, n_h) map on r >= 0 -> (n_h, 2 n_r - 1) image on -r_max..r_max (row = height)."""
    return np.concatenate([occ[:0:-1], occ], axis=0).T


def extent(arrays):
    r, h = arrays["r_over_R"], arrays["h_over_R"]
    dr = r[1] - r[0] if r.size > 1 else 1.0
    dh = h[1] - h[0] if h.size > 1 else dr
    return [-r[-1] - dr / 2, r[-1] + dr / 2, -dh / 2, h[-1] + dh / 2]


def occ_norm(vmax: float):
    from matplotlib import colors

    return colors.PowerNorm(gamma=_OCC_GAMMA, vmin=0.0, vmax=max(vmax, 1e-12))


def draw_occurrence(ax, arrays, norm, labels=True):
    """Mirrored occurrence map on ax; returns the image (or None if not accumulated)."""
    if "occurrence" not in arrays:
        ax.text(0.5, 0.5, "occurrence not accumulated", ha="center", va="center",
                transform=ax.transAxes)
        return None
    im = ax.imshow(mirror(arrays["occurrence"]), origin="lower", extent=extent(arrays),
                   aspect="equal", cmap=OCC_CMAP, norm=norm, interpolation="nearest")
    if labels:
        ax.set_xlabel("r/R")
        ax.set_ylabel("h/R")
    return im


def save_png(fig, path: Path) -> Path:
    # Fixed metadata keeps the bytes of a redraw identical (no software/date stamp).
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    pyplot().close(fig)
    return path


class FigureSlot:
    """One figure drawn on again and again, for a series of pictures of one size.

    `subplots` clears it and lays out new axes, `save` writes a PNG without closing it. A
    picture comes out as it would on a figure of its own (the figure is cleared of every
    axes, text and title first; the layout is computed again for each picture), but the
    canvas and its renderer are kept, and with them matplotlib's caches of text metrics and
    glyphs, which are most of the cost of a figure after the first.
    """

    def __init__(self, figsize, layout="constrained"):
        self.figsize = tuple(figsize)
        self.layout = layout
        self._fig = None

    @property
    def fig(self):
        if self._fig is None:
            self._fig = pyplot().figure(figsize=self.figsize, layout=self.layout)
        return self._fig

    def subplots(self, *args, **kwargs):
        """The figure cleared, with fresh axes as `Figure.subplots` gives them."""
        self.fig.clear()
        return self.fig.subplots(*args, **kwargs)

    def axes_at(self, *boxes):
        """Fresh axes at these [left, bottom, width, height] boxes (figure fractions), for a
        figure without a layout engine and nothing on it but axes and its title (the old
        axes are taken off, not cleared first: clearing them would cost as much as making
        the new ones)."""
        for ax in list(self.fig.axes):
            self.fig.delaxes(ax)
        return [self.fig.add_axes(box) for box in boxes]

    def save(self, path: Path) -> Path:
        # Fixed metadata keeps the bytes of a redraw identical (no software/date stamp).
        self.fig.savefig(path, dpi=DPI, metadata={"Software": None})
        return path

    def close(self):
        if self._fig is not None:
            pyplot().close(self._fig)
            self._fig = None


_SLOTS: dict = {}


def figure_slot(figsize, layout="constrained") -> FigureSlot:
    """This process's FigureSlot of that size and layout engine (one of each, kept until
    close_figure_slots)."""
    key = (tuple(figsize), layout)
    if key not in _SLOTS:
        _SLOTS[key] = FigureSlot(*key)
    return _SLOTS[key]


def close_figure_slots():
    """Close every figure figure_slot kept (after a run's figures are drawn)."""
    for slot in _SLOTS.values():
        slot.close()
    _SLOTS.clear()


def draw_profile(ax, arrays, meta, color="C0", label=None, narrow_label=None):
    """R_h(h) with its stderr band and the continuum narrow band (dashed)."""
    drew = False
    if "R_h" in arrays:
        h = arrays["h_over_R"]
        R, e = arrays["R_h"], arrays["R_h_stderr"]
        ax.plot(R, h, color=color, lw=1.8, label=label or r"$R_h$ (fluctuating band)")
        e0 = np.where(np.isfinite(e), e, 0.0)
        # R_h is a radius: an error band reaching past the axis is clipped at r = 0.
        ax.fill_betweenx(h, np.clip(R - e0, 0.0, None), R + e0, where=np.isfinite(R),
                         color=color, alpha=0.25, lw=0)
        drew = bool(np.isfinite(R).any())
    prof = narrow_profile(narrow_key(meta))
    if prof is None:                     # no continuum band for these controls: draw none
        return drew
    ax.plot(prof[:, 0], prof[:, 1], ls="--", color=color if label else "k", lw=1.3,
            label=narrow_label or "narrow band (continuum)")
    return drew
