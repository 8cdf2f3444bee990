"""The animation: each instantaneous band of one replica over the occurrence map accumulated so
far, one frame per kept band (at most MAX_FRAMES, evenly), as a looping GIF.

The figure is laid out and drawn once; a frame is that picture with what changes put back
on it (common.py's drawing of the map, in the order a whole draw paints): the map's pixels
written from a table of which map cell each pixel shows (read once from the figure itself),
the band, the axes' frame, the band counter of the title and the legend over them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import (OCC_CMAP, OCC_LABEL, case_label, extent, mirror, occ_norm, pyplot)

__all__ = ["select_animation", "frame_bands", "animation_frames", "gif_frames", "write_gif",
           "draw_animation", "MAX_FRAMES", "FPS"]

#: At most this many frames (bands are subsampled evenly), frames per second.
MAX_FRAMES = 48
FPS = 10


def select_animation(cases, summary):
    hit = next(((s, a) for s, a in cases if "bands_sample" in a), None)
    if hit is None:
        raise ValueError("animation needs a case saved with bands_sample "
                         "(result.extra['bands_sample']); none of the run's cases has one")
    return hit


def frame_bands(hit) -> np.ndarray:
    """The kept bands the animation shows, one per frame (at most MAX_FRAMES, evenly)."""
    K = hit[1]["bands_sample"].shape[0]
    return np.unique(np.linspace(0, K - 1, min(K, MAX_FRAMES)).round().astype(int))


class _Frame:
    """The animation's figure: laid out once, then painted band after band."""

    def __init__(self, hit):
        stem, arr = hit
        self.arr = arr
        self.K = arr["bands_sample"].shape[0]
        self.R_over_d = int(arr["meta"]["R_over_d"])
        ext = extent(arr)
        # Size the frame to the section (aspect="equal") plus room for the title and labels.
        self.fig, ax = pyplot().subplots(
            figsize=(10, 8.2 * (ext[3] - ext[2]) / (ext[1] - ext[0]) + 1.8), layout="constrained")
        self.ax = ax
        self.counts = np.zeros((arr["r_over_R"].size, arr["h_over_R"].size))
        self.im = ax.imshow(mirror(self.counts), origin="lower", extent=ext, aspect="equal",
                            cmap=OCC_CMAP, norm=occ_norm(1.0), interpolation="nearest")
        self.fig.colorbar(self.im, cax=ax.inset_axes([1.015, 0.0, 0.02, 1.0]),
                          label=OCC_LABEL + "\n(bands so far)")
        self.right, = ax.plot([], [], color="cyan", lw=2.0, label="instantaneous band")
        self.left, = ax.plot([], [], color="cyan", lw=2.0)
        ax.set_xlabel("r/R")
        ax.set_ylabel("h/R")
        self.legend = ax.legend(loc="upper right", fontsize=9)
        self.title = ax.set_title("")
        self.label = f"case {stem}: {case_label(arr['meta'])}"

    def counter(self, k: int) -> str:
        return f"band {k + 1} of {self.K} (replica 0)"

    def add_band(self, k: int):
        """Band k into the map accumulated so far, the band drawn, the title counted."""
        path = self.arr["bands_sample"][k]
        path = path[path[:, 0] >= 0]
        self.counts[path[:, 0], path[:, 1]] += 1      # a path visits each node at most once
        r, h = path[:, 0] / self.R_over_d, path[:, 1] / self.R_over_d
        self.right.set_data(r, h)
        self.left.set_data(-r, h)
        self.title.set_text(f"{self.label}\n{self.counter(k)}")
        return path

    def rgb(self) -> np.ndarray:
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def whole(self, k: int) -> np.ndarray:
        """The figure drawn whole at band k (laid out again: what the painted frames are
        checked against)."""
        self.im.set_data(mirror(self.counts / (k + 1)))
        self.fig.canvas.draw()
        return self.rgb()

    def freeze(self, k: int):
        """Keep the layout drawn at band k (a second draw, as constrained layout settles
        after the first), and the picture of everything that does not change as the
        background; the table of map pixels read off the figure."""
        canvas = self.fig.canvas
        self.im.set_data(mirror(self.counts / (k + 1)))
        canvas.draw()
        self.fig.set_layout_engine("none")
        # The map's pixels: which cell each shows, read off the figure with the map's image
        # replaced by cell numbers coded as colours, drawn twice on a cleared canvas (the
        # code and its complement: a pixel is the map's where the two add up to white; the
        # image alone, as a whole draw draws it, since nothing else drawn there is kept).
        shape = self.counts.shape
        n_r, n_h = 2 * shape[0] - 1, shape[1]
        code = np.arange(1, n_r * n_h + 1, dtype=np.uint32).reshape(n_h, n_r)
        rgba = np.stack([(code >> s) & 255 for s in (0, 8, 16)] + [np.full_like(code, 255)], -1)
        norm, cmap = self.im.norm, self.im.cmap
        renderer = canvas.get_renderer()
        reads = []
        for img in (rgba, 255 - rgba):
            img = img.astype(np.uint8)
            img[..., 3] = 255
            self.im.set_data(img)
            renderer.clear()
            self.ax.draw_artist(self.im)
            reads.append(np.asarray(canvas.buffer_rgba())[..., :3].astype(np.uint32))
        self.im.set_data(np.zeros((n_h, n_r)))
        self.im.set_norm(norm)
        self.im.set_cmap(cmap)
        on = ((reads[0] + reads[1]) == 255).all(axis=-1)
        cell = (reads[0][..., 0] | (reads[0][..., 1] << 8) | (reads[0][..., 2] << 16))[on] - 1
        # as flat pixel numbers of the RGBA buffer seen as one uint32 a pixel
        self.map_pixels = np.flatnonzero(on)
        self.map_cell = cell.astype(np.intp)
        # what paint draws is left out of the background
        for artist in (self.im, self.right, self.left, *self.ax.spines.values(), self.legend):
            artist.set_animated(True)
        # the title is background: its counter line is cleared and drawn per frame by a text
        # of its own at the same place (the last line of a title sits on its anchor)
        self.title.set_text(f"{self.label}\n{self.counter(k)}")
        canvas.draw()
        self.count_text = self.ax.text(0, 0, self.counter(self.K - 1),
                                       transform=self.title.get_transform())
        self.count_text.update_from(self.title)
        self.count_text.set_position(self.title.get_position())
        self.count_text.set_animated(True)
        # cleared before the counter is drawn: its box at the widest count, and a pixel
        (x0, y0), (x1, y1) = self.count_text.get_window_extent(canvas.get_renderer()).get_points()
        self.count_box = (int(np.floor(x0)) - 1, int(np.ceil(x1)) + 1,
                          int(np.floor(y0)) - 1, int(np.ceil(y1)) + 1)
        self.background = canvas.copy_from_bbox(self.fig.bbox)
        self.height, width = reads[0].shape[:2]
        # what a frame after the first changes, as (x0, y0, x1, y1) pixel columns and rows:
        # the axes (map, band, frame, legend; their frame's line and a pixel more) and the
        # counter line
        ax = self.ax.get_window_extent(canvas.get_renderer())
        xa, xb, ya, yb = self.count_box
        x0, x1 = min(int(np.floor(ax.x0)), xa) - 2, max(int(np.ceil(ax.x1)), xb) + 2
        y0, y1 = min(int(np.floor(ax.y0)), ya) - 2, max(int(np.ceil(ax.y1)), yb) + 2
        self.changes = (max(x0, 0), max(self.height - y1, 0), min(x1, width),
                        min(self.height - y0, self.height))

    def paint(self, k: int) -> np.ndarray:
        """The frame at band k on the frozen background."""
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        buf = np.asarray(canvas.buffer_rgba())
        values = mirror(self.counts / (k + 1))
        colours = self.im.cmap(self.im.norm(values), bytes=True)
        buf.view(np.uint32).reshape(-1)[self.map_pixels] = \
            colours.view(np.uint32).reshape(-1)[self.map_cell]
        for artist in (self.right, self.left, *self.ax.spines.values()):
            self.ax.draw_artist(artist)
        xa, xb, ya, yb = self.count_box           # display y grows upwards; rows downwards
        buf[self.height - yb:self.height - ya, xa:xb] = (255, 255, 255, 255)
        self.count_text.set_text(self.counter(k))
        self.ax.draw_artist(self.count_text)
        self.ax.draw_artist(self.legend)
        return self.rgb()

    def close(self):
        pyplot().close(self.fig)


def animation_frames(hit, whole: bool = False, frames=None, changes: list | None = None):
    """The animation's frames: each kept band of replica 0 over the occurrence map accumulated
    so far.

    The first frame is a whole draw, which lays the figure out; the layout of the next draw
    is kept (constrained layout keeps moving the panel on later draws, by less than a
    millionth of the figure: a frame drawn whole differs from these by at most 1 of 255 in
    a few antialiased pixels of the band), and each later frame is painted on the picture
    of what does not change (_Frame).

    A range of the frames (`frames`) is drawn as the whole animation would draw them (each
    after its own first frame is laid out as the first frame is), so the animation may be
    drawn in parts, in several processes, and put together.

    Args:
        hit: (stem, arrays) of the case, as select_animation gives it.
        whole: draw every frame as a whole figure, laid out afresh (the plain way, many
            times slower: what the painted frames are checked against).
        frames: the frame numbers to draw, a range (default: all, range(len(frame_bands))).
        changes: if a list, the box (x0, y0, x1, y1) of the pixels in which each frame may
            differ from the one before is appended to it (rows from the top; None: anywhere,
            the first two frames).
    Returns:
        (n_frames, height, width, 3) uint8 RGB.
    """
    frames_at = frame_bands(hit)
    wanted = range(frames_at.size) if frames is None else frames
    fig = _Frame(hit)
    out = []
    try:
        last = frames_at[wanted[-1]] if len(wanted) else -1
        for k in range(last + 1):
            fig.add_band(k)
            i = int(np.searchsorted(frames_at, k))
            if i >= frames_at.size or frames_at[i] != k or i not in wanted:
                continue
            if whole or i == 0:
                out.append(fig.whole(k))
                if changes is not None:
                    changes.append(None)
                continue
            if not hasattr(fig, "background"):
                if not out:
                    fig.whole(k)               # the first frame's layout, as frame 0's
                fig.freeze(k)
            out.append(fig.paint(k))
            if changes is not None:      # the first painted frame differs from the whole one
                changes.append(fig.changes if i >= 2 else None)    # everywhere, a little
    finally:
        fig.close()
    return np.stack(out) if out else np.zeros((0, 0, 0, 3), np.uint8)


def gif_frames(hit, frames=None) -> list:
    """animation_frames as the GIF holds them, encoded (bytes, one item a frame; write_gif
    puts them together): the first frame whole, each later one only the box of what a frame
    can change, each with its own palette of 256 colours. Done where the frames are drawn,
    so the parts of an animation are reduced and encoded in the processes that draw them."""
    from PIL import GifImagePlugin, Image

    boxes = []
    rgb = animation_frames(hit, frames=frames, changes=boxes)
    out = []
    for frame, box in zip(rgb, boxes):
        x0, y0, x1, y1 = box or (0, 0, frame.shape[1], frame.shape[0])
        part = Image.fromarray(np.ascontiguousarray(frame[y0:y1, x0:x1]))
        part = part.convert("P", palette=Image.Palette.ADAPTIVE)
        # disposal 1: the next frame is drawn over this one (only its box is stored)
        out.append(b"".join(GifImagePlugin.getdata(
            part, offset=(x0, y0), duration=int(1000 / FPS), disposal=1,
            include_color_table=True)))
    return out


def write_gif(frames, out_dir: Path) -> list:
    """animation.gif of gif_frames' frames (all of them, in order): FPS frames a second,
    looping, the canvas the size of the first frame (which is whole)."""
    import struct

    first = frames[0]
    # the first frame's image descriptor: "," left top width height (little-endian)
    at = first.index(b",", first.index(b"!\xf9") + 8)
    width, height = struct.unpack("<HH", first[at + 5:at + 9])
    out = out_dir / "animation.gif"
    with open(out, "wb") as fp:
        fp.write(b"GIF89a" + struct.pack("<HHBBB", width, height, 0, 0, 0))
        fp.write(b"!\xff\x0bNETSCAPE2.0\x03\x01" + struct.pack("<H", 0) + b"\x00")  # loop
        for frame in frames:
            fp.write(frame)
        fp.write(b";")
    return [out]


def draw_animation(hit, out_dir: Path) -> list:
    return write_gif(gif_frames(hit), out_dir)
