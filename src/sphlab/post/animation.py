"""The animation of a run: ``plots/animation.mp4`` when imageio-ffmpeg is installed
(``pip install sphlab[video]``), else ``plots/animation.gif``.

:class:`FrameRecorder` draws the frames one at a time, during the run (on the output thread, as
the snapshots are written) or from the snapshot files afterwards (:func:`animate`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..config import CaseError
from ..io.atomic import atomic_path
from ..io.run_folder import ANIMATION_NAME, load_run, snapshot_times
from ..io.snapshots import read_snapshot
from ..particles import FLUID
from .plotting import (colour_bar_extend, colour_limits, default_field, field_label, field_values, frame_limits,
                       scatter_particles, side_view, spacing)
from .presentation import presentation

ANIMATION_FRAMES = 30  # frames of the animation a run writes


def _ffmpeg_exe() -> str | None:
    """The ffmpeg binary of imageio-ffmpeg (``pip install sphlab[video]``), or None."""
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or no binary for this platform
        return None


def _write_gif(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """Frames (RGB arrays) as a looping GIF, one palette for all (the first frame's, which holds
    the colour bar: every colour of the field is in it)."""
    from PIL import Image
    first = Image.fromarray(frames[0]).quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [first] + [Image.fromarray(f).quantize(palette=first, dither=Image.Dither.NONE) for f in frames[1:]]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def _write_mp4(path: Path, frames: list[np.ndarray], fps: int, exe: str) -> None:
    """Frames (RGB arrays) as an H.264 MP4 through the ffmpeg binary of imageio-ffmpeg."""
    import subprocess
    height, width = frames[0].shape[:2]
    pad_w, pad_h = width + width % 2, height + height % 2  # yuv420p needs even sizes
    with atomic_path(path) as tmp:
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
               "-r", str(fps), "-i", "-", "-vf", f"pad={pad_w}:{pad_h}", "-c:v", "libx264", "-pix_fmt", "yuv420p",
               "-b:v", "1800k", "-f", "mp4", str(tmp)]
        proc = subprocess.run(cmd, input=b"".join(np.ascontiguousarray(f).tobytes() for f in frames),
                              capture_output=True)
        if proc.returncode != 0:
            raise RuntimeError(f"ffmpeg failed: {proc.stderr.decode(errors='replace').strip()[:200]}")


def frame_pick(n_snapshots: int, max_frames: int) -> np.ndarray:
    """Indices of the snapshots an animation shows: at most ``max_frames``, evenly spaced, the
    first and the last included."""
    return np.unique(np.round(np.linspace(0, n_snapshots - 1, min(max_frames, n_snapshots))).astype(int))


def animation_limits(params: dict, info: dict, field: str) -> tuple[float, float] | None:
    """Colour limits of an animation known before the run (the case's own, see
    :mod:`sphlab.post.presentation`), or None."""
    own = presentation(params.get("case", "")).animation_limits
    return None if own is None else own(params, info, field)


class FrameRecorder:
    """The frames of an animation, drawn one at a time as snapshots come (during a run, on the
    output thread, or from the files afterwards), each at once turned into pixels.

    The axes, walls, colour bar and the title's place are drawn once, by Matplotlib, with the
    first frame. Each frame is then painted straight from the arrays into a copy of those pixels
    (:class:`FramePainter`: a disc of one particle spacing per fluid particle, coloured through
    the colour map's table, and the title's text), far faster than Matplotlib's scatter and text
    drawing. Uses its own figure (no pyplot state), so it can draw on any one thread.
    """

    def __init__(self, params: dict, summary: dict, field: str, limits: tuple[float, float], dpi: int = 72,
                 wanted: set[int] | None = None):
        """``wanted``: the snapshot indices whose frames a run asks for (:meth:`add` is called
        for those only)."""
        self.wanted = wanted if wanted is not None else set()
        self.params = params
        self.summary = summary
        self.case = params.get("case", "")
        self.field = field
        self.limits = limits
        self.dpi = dpi
        self.pixels: dict[int, np.ndarray] = {}  # snapshot index -> RGB frame
        self._painter: FramePainter | None = None

    def _setup(self, t: float, fields: dict) -> None:
        self._painter = cached_panel(self.params, self.summary, fields, self.field, self.limits, dpi=self.dpi,
                                     title=self._title_text(t))

    def _title_text(self, t: float) -> str:
        return f"{self.case}: {field_label(self.field)}, t = {t:.3f} s"

    def add(self, index: int, t: float, fields: dict) -> None:
        """Draw the frame of snapshot ``index`` (time ``t``, its arrays ``fields``; a 3D run's
        seen from the side, :func:`~sphlab.post.plotting.side_view`)."""
        fields = side_view(fields, spacing(self.summary, fields["x"][fields["kind"] == FLUID]))
        if self._painter is None:
            self._setup(t, fields)
        fl = fields["kind"] == FLUID
        self.pixels[index] = self._painter.paint(fields["x"][fl], field_values(fields, self.field)[fl],
                                                 self._title_text(t))

    def write(self, run_dir: Path, indices, *, fps: int = 8, fmt: str | None = None) -> Path:
        """Encode the frames of the snapshots ``indices`` (in order) as ``plots/animation.mp4``
        (imageio-ffmpeg installed, and ``fmt`` not "gif") or ``plots/animation.gif``."""
        pixels = [self.pixels[int(k)] for k in indices]
        exe = None if fmt == "gif" else _ffmpeg_exe()
        suffix = ".mp4" if exe else ".gif"
        path = Path(run_dir) / "plots" / f"{ANIMATION_NAME}{suffix}"
        path.parent.mkdir(parents=True, exist_ok=True)
        if exe:
            _write_mp4(path, pixels, fps, exe)
        else:
            _write_gif(path, pixels, fps)
        other = path.with_suffix(".gif" if suffix == ".mp4" else ".mp4")
        if other.exists():  # one animation per run folder: drop one of the other format
            other.unlink()
        return path


def particle_panel(params: dict, summary: dict, fields: dict, field: str, limits: tuple[float, float], *,
                   dpi: int, title: str, width: float = 7.0) -> "FramePainter":
    """The painter of one picture of the particles coloured by ``field`` on the colour scale
    ``limits``: Matplotlib draws, once, the axes of the case's frame with the walls of the
    snapshot ``fields`` (they do not move), the colour bar and the title's place (``title``, the
    longest a frame will show); :meth:`FramePainter.paint` then paints each state. ``width``
    (inches): the picture's; its height is what the frame's aspect asks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    case = params.get("case", "")
    fluid0 = fields["kind"] == FLUID
    dx = spacing(summary, fields["x"][fluid0])
    xlim, ylim = frame_limits(params, case, fields["x"], dx)
    aspect = (ylim[1] - ylim[0]) / max(xlim[1] - xlim[0], 1e-30)
    height = float(np.clip(width * aspect * 0.85 + 0.9, 2.4, width))
    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    ax, cax = fixed_panel_axes(fig, width, height, aspect)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    cmap = "inferno" if field == "T" else "plasma" if field == "speed" else "viridis"
    sc = scatter_particles(ax, fields, field, field_label(field), cmap=cmap, vmin=limits[0], vmax=limits[1], dx=dx,
                           marker=presentation(case).marker, cax=cax)
    if "axis_names" in fields:  # a 3D run's side view
        ax.set_xlabel(f"{fields['axis_names'][0]} (m)")
        ax.set_ylabel(f"{fields['axis_names'][1]} (m)")
    title_artist = ax.set_title(title, y=1.0)
    colour = title_artist.get_color()
    sc.set_visible(False)  # painted by the painter, over the background drawn here
    title_artist.set_color("none")  # (drawn in no colour: the painter writes the frame's own title there)
    fig.canvas.draw()  # the background, once
    return FramePainter(fig, ax, sc, title_artist, dx, colour)


PANEL_CACHE = "panels"
"""The folder of the particle panels' backgrounds under the cache folder
(:func:`sphlab._cache.cache_root`, beside the compiled kernels): :func:`cached_panel`."""

PANELS_KEPT = 64
"""Backgrounds the cache keeps at most (those used last): each run of other settings adds its own,
and a background is a picture's pixels, uncompressed."""


def _panel_key(params: dict, summary: dict, fields: dict, field: str, limits, dpi: int, title: str,
               width: float) -> str | None:
    """The name of a panel's background in the cache: a hash of everything it is drawn from (the
    arguments of :func:`particle_panel`, the particles' places and kinds, the colour bar's arrows,
    Matplotlib's settings and font, the versions of the libraries and the source of the modules
    that draw it); None where a module that draws it has no source file to hash (a case's frame
    defined in a notebook): that panel is drawn each time."""
    import hashlib
    import inspect
    import json
    import sys

    import matplotlib
    import PIL
    from matplotlib import font_manager

    from .._version import __version__
    digest = hashlib.sha256()
    frame = presentation(params.get("case", "")).frame_limits
    sources = [sys.modules[__name__], sys.modules[scatter_particles.__module__]]
    if frame is not None:
        sources.append(inspect.getmodule(frame))
    files = [getattr(module, "__file__", None) for module in sources]
    if not all(files):
        return None
    fluid = fields["kind"] == FLUID
    parts = [__version__, matplotlib.__version__, PIL.__version__, np.__version__,
             repr(sorted((k, repr(v)) for k, v in dict.items(matplotlib.rcParams))),
             font_manager.findfont(font_manager.FontProperties()),
             json.dumps(params, sort_keys=True, default=repr),
             json.dumps(summary.get("info", {}), sort_keys=True, default=repr),
             field, repr([float(v) for v in limits]), repr(int(dpi)), title, repr(float(width)),
             colour_bar_extend(field_values(fields, field)[fluid], limits[0], limits[1])]
    for part in parts:
        digest.update(part.encode("utf-8", "surrogatepass") + b"\0")
    for name in ("x", "kind"):
        array = np.ascontiguousarray(fields[name])
        digest.update(f"{array.dtype.str}{array.shape}".encode() + array.tobytes())
    for file in files:
        digest.update(Path(file).read_bytes())
    return digest.hexdigest()[:40]


def cached_panel(params: dict, summary: dict, fields: dict, field: str, limits: tuple[float, float], *,
                 dpi: int, title: str, width: float = 7.0) -> "FramePainter":
    """The painter of :func:`particle_panel`, its background drawn by Matplotlib once for all runs:
    a background found in the cache folder (:data:`PANEL_CACHE`, under a hash of everything it is
    drawn from: :func:`_panel_key`) is read from there, far faster than drawn, else drawn and
    saved there. Its frames are the same pixels either way. On the default dam break this spares
    the fields figure two backgrounds and the animation one, at the end of each run after the
    first. A cache that cannot be read or written is drawn around."""
    from .._cache import cache_root
    try:
        key = _panel_key(params, summary, fields, field, limits, dpi, title, width)
    except OSError:  # a source file that cannot be read
        key = None
    if key is None:
        return particle_panel(params, summary, fields, field, limits, dpi=dpi, title=title, width=width)
    path = cache_root() / PANEL_CACHE / f"{key}.npz"
    try:
        with np.load(path) as saved:
            painter = FramePainter.from_state(saved)
        try:
            os.utime(path)  # (used now: the pruning keeps it)
        except OSError:
            pass
        return painter
    except Exception:  # not there yet (or unreadable: drawn again, and written anew)
        pass
    painter = particle_panel(params, summary, fields, field, limits, dpi=dpi, title=title, width=width)
    state = painter.state()
    if state is not None:
        try:
            with atomic_path(path) as tmp:
                np.savez(tmp, **state)
            _prune_panels(path.parent)
        except OSError:  # a read-only cache: the next run draws it again
            pass
    return painter


def _prune_panels(folder: Path) -> None:
    """Remove all but the :data:`PANELS_KEPT` backgrounds used last from ``folder``."""
    def used(path: Path) -> float:
        try:
            return path.stat().st_mtime
        except OSError:  # (removed meanwhile by another run)
            return 0.0
    kept = sorted((p for p in folder.glob("*.npz") if not p.name.startswith(".")), key=used, reverse=True)
    for path in kept[PANELS_KEPT:]:
        try:
            path.unlink()
        except OSError:
            pass


# the fixed margins of a particle panel (inches): tick labels and axis label on the left and at
# the bottom, the title on top, the colour bar with its ticks and label on the right
PANEL_LEFT, PANEL_BOTTOM, PANEL_TOP = 0.78, 0.52, 0.36
PANEL_BAR_PAD, PANEL_BAR_WIDTH, PANEL_BAR_ROOM = 0.14, 0.14, 0.95


def fixed_panel_axes(fig, width: float, height: float, aspect: float):
    """The axes of a particle panel (``aspect``: the frame's height over its width, drawn at
    equal scales) and of its colour bar, placed at fixed margins: Matplotlib's constrained layout
    would cost more than the rest of the panel's drawing."""
    room_w = width - PANEL_LEFT - PANEL_BAR_PAD - PANEL_BAR_WIDTH - PANEL_BAR_ROOM
    room_h = height - PANEL_BOTTOM - PANEL_TOP
    w = max(min(room_w, room_h / max(aspect, 1e-30)), 0.1)
    h = max(w * aspect, 0.1)
    left = PANEL_LEFT + 0.5 * (room_w - w)  # the panel and its colour bar centred
    bottom = PANEL_BOTTOM + 0.5 * (room_h - h)
    ax = fig.add_axes((left / width, bottom / height, w / width, h / height))
    bar_h = min(room_h, max(h, 1.5))  # (a short one would show one or two ticks)
    cax = fig.add_axes(((left + w + PANEL_BAR_PAD) / width, (bottom + 0.5 * (h - bar_h)) / height,
                        PANEL_BAR_WIDTH / width, bar_h / height))
    return ax, cax


class FramePainter:
    """The pixels of one frame: the background of a figure drawn once (axes, walls, colour bar),
    the fluid particles painted over it as discs one particle spacing across, clipped to the
    axes, coloured as the hidden scatter ``sc`` would be (its colour map and limits), and the
    title's text in the title's place and font (Pillow, with the font file Matplotlib uses)."""

    def __init__(self, fig, ax, sc, title, dx: float, title_colour):
        from matplotlib import font_manager
        from matplotlib.colors import to_rgb
        from PIL import ImageFont
        self.figure = fig  # (drawn: its artists say where each thing lies)
        self.background = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        self.height = self.background.shape[0]
        self.to_pixels = ax.transData.frozen()  # data -> display (origin at the bottom left)
        box = ax.bbox
        self.clip = (int(np.ceil(box.x0)), int(np.floor(box.x1)), int(np.ceil(box.y0)), int(np.floor(box.y1)))
        dx_pixels = abs(self.to_pixels.transform([[dx, 0.0]])[0, 0] - self.to_pixels.transform([[0.0, 0.0]])[0, 0])
        self.shift, self.stamp = disc_offsets(0.95 * dx_pixels)
        self.norm = sc.norm
        self.table = (np.asarray(sc.cmap(np.linspace(0.0, 1.0, 256)))[:, :3] * 255.0 + 0.5).astype(np.uint8)
        renderer = fig.canvas.get_renderer()
        extent = title.get_window_extent(renderer)
        self.title_at = (0.5 * (extent.x0 + extent.x1), self.height - 0.5 * (extent.y0 + extent.y1))
        prop = title.get_fontproperties()
        self.font = ImageFont.truetype(font_manager.findfont(prop), max(int(round(prop.get_size_in_points()
                                                                                      * fig.dpi / 72.0)), 1))
        self.title_colour = tuple(int(255 * c + 0.5) for c in to_rgb(title_colour))

    def state(self) -> dict[str, np.ndarray] | None:
        """What :meth:`from_state` needs to paint the same frames, as arrays (for the cache of
        :func:`cached_panel`); None for a panel it cannot rebuild (a colour scale other than
        linear, axes that are not)."""
        from matplotlib.colors import Normalize
        from matplotlib.transforms import Affine2D
        if type(self.norm) is not Normalize or not isinstance(self.to_pixels, Affine2D) or self.norm.clip:
            return None
        return {"background": self.background, "to_pixels": np.asarray(self.to_pixels.get_matrix()),
                "clip": np.asarray(self.clip, dtype=np.int64), "shift": np.float64(self.shift),
                "stamp": np.asarray(self.stamp, dtype=np.int64).reshape(-1, 2),
                "norm": np.asarray([self.norm.vmin, self.norm.vmax], dtype=np.float64), "table": self.table,
                "title_at": np.asarray(self.title_at, dtype=np.float64), "font": np.str_(self.font.path),
                "font_size": np.int64(self.font.size), "title_colour": np.asarray(self.title_colour, dtype=np.int64)}

    @classmethod
    def from_state(cls, state) -> "FramePainter":
        """A painter from :meth:`state`'s arrays (its ``figure`` is None: nothing was drawn here)."""
        from matplotlib.colors import Normalize
        from matplotlib.transforms import Affine2D
        from PIL import ImageFont
        painter = cls.__new__(cls)
        painter.figure = None
        painter.background = np.array(state["background"], dtype=np.uint8)
        painter.height = painter.background.shape[0]
        painter.to_pixels = Affine2D(np.array(state["to_pixels"], dtype=np.float64))
        painter.clip = tuple(int(v) for v in state["clip"])
        painter.shift = float(state["shift"])
        painter.stamp = [(int(dc), int(dr)) for dc, dr in state["stamp"]]
        vmin, vmax = (float(v) for v in state["norm"])
        painter.norm = Normalize(vmin=vmin, vmax=vmax)
        painter.table = np.array(state["table"], dtype=np.uint8)
        painter.title_at = tuple(float(v) for v in state["title_at"])
        painter.font = ImageFont.truetype(str(state["font"]), int(state["font_size"]))
        painter.title_colour = tuple(int(v) for v in state["title_colour"])
        return painter

    def paint(self, x: np.ndarray, values: np.ndarray, title: str) -> np.ndarray:
        """The RGB frame of fluid particles at ``x`` with ``values``, under ``title``."""
        from PIL import Image, ImageDraw
        frame = self.background.copy()
        if len(x):
            at = self.to_pixels.transform(x)
            col = np.floor(at[:, 0] + self.shift).astype(np.int64)
            row = np.floor(at[:, 1] + self.shift).astype(np.int64)
            scaled = np.ma.filled(self.norm(values), np.nan)
            drawn = np.isfinite(scaled)  # NaN (or infinite) values are not drawn, as in Matplotlib's scatter
            index = np.clip(np.nan_to_num(scaled * 255.0, nan=0.0), 0, 255).astype(np.int64)
            colours = self.table[index]
            x0, x1, y0, y1 = self.clip
            for dc, dr in self.stamp:
                c, r = col + dc, row + dr
                inside = drawn & (c >= x0) & (c < x1) & (r >= y0) & (r < y1)
                frame[self.height - 1 - r[inside], c[inside]] = colours[inside]
        image = Image.fromarray(frame)
        ImageDraw.Draw(image).text(self.title_at, title, font=self.font, fill=self.title_colour, anchor="mm")
        return np.asarray(image).copy()


def disc_offsets(diameter: float) -> tuple[float, list[tuple[int, int]]]:
    """The stamp of a disc ``diameter`` pixels across: the shift of its first pixel from the
    centre, and the offsets (column, row) of its pixels from there (a full square up to 3 pixels
    across, so that neighbours one spacing apart leave no gap)."""
    side = max(int(np.ceil(diameter)), 1)
    centre = 0.5 * (side - 1)
    offsets = [(dc, dr) for dr in range(side) for dc in range(side)
               if side <= 3 or (dc - centre) ** 2 + (dr - centre) ** 2 <= (0.5 * side) ** 2]
    return -centre, offsets


def animate(run_dir: Path, field: str | None = None, *, max_frames: int = ANIMATION_FRAMES, fps: int = 8, dpi: int = 72,
            fmt: str | None = None, recorded: FrameRecorder | None = None) -> Path:
    """Animate the particles coloured by ``field`` over the run's snapshots (at most
    ``max_frames`` of them, evenly spaced, first and last included; one colour scale for all:
    the 1st to 99th percentile of the field over the frames).

    Writes ``plots/animation.mp4`` (imageio-ffmpeg installed) or ``plots/animation.gif``;
    ``fmt="gif"`` forces the GIF. Every frame shows the simulated time. Returns the path.

    ``recorded``: frames a run drew while it ran (:class:`FrameRecorder`); used when it holds
    every frame this call would draw, in the same field and size.
    """
    run_dir = Path(run_dir)
    params, summary = load_run(run_dir)
    case = params.get("case", "")
    snaps, times = snapshot_times(run_dir)
    if not snaps:
        raise CaseError(f"{run_dir} has no snapshots")
    pick = frame_pick(len(snaps), max_frames)
    if (recorded is not None and recorded.dpi == dpi and (field is None or field == recorded.field)
            and all(int(k) in recorded.pixels for k in pick)):
        return recorded.write(run_dir, pick, fps=fps, fmt=fmt)
    frames = [read_snapshot(snaps[k]) for k in pick]
    first = frames[0][2]
    name = field or default_field(case, first)
    field_values(first, name)  # fails early, with the list of fields, on a wrong name
    everything = np.concatenate([field_values(f, name)[f["kind"] == FLUID] for _, _, f in frames])
    recorder = FrameRecorder(params, summary, name, colour_limits(everything, 1.0, 99.0), dpi=dpi)
    for k, (t, _, f) in zip(pick, frames):
        recorder.add(int(k), t, f)
    return recorder.write(run_dir, pick, fps=fps, fmt=fmt)

