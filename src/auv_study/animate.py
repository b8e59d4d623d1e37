"""``python -m cosim animate RESULT --out run.mp4|run.gif``: a run as a moving picture.

Per run, a column: on top the vehicle (a hull outline pointed by ψ, at x, y, z) moving along
the reference path with its trail; below it the four thrust demands against the ±1 limits,
drawn up to the frame's time. A time readout and the run's events (a line where each acts,
its name while it is active) are on every frame. Matplotlib's writers: Pillow for GIF,
FFmpeg from the imageio-ffmpeg wheel for MP4 (no system ffmpeg needed).

A frame shows ``speed / fps`` seconds of simulated time more than the one before: at the
default ``speed = 1`` the video runs in real time.
"""

from __future__ import annotations

import contextlib
import math
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.base.errors import CosimError, InputError
from cosim.tools.plots import plt

from .figures import events_of, read_run, style

#: Hull outline in the body frame [m]: a pointed ellipse, nose along +x.
HULL_LENGTH = 0.6
THRUSTS = ("T1", "T2", "T3", "T4")
WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}
MAX_FRAMES = 20_000


def hull(x: float, y: float, z: float, psi: float) -> tuple[np.ndarray, ...]:
    """The hull outline at (x, y, z), pointed by ψ: three arrays (x, y, z) of a closed line."""
    a = np.linspace(0.0, 2.0 * np.pi, 25)
    bx = 0.5 * HULL_LENGTH * np.cos(a)
    by = 0.15 * HULL_LENGTH * np.sin(a) * (1.0 - 0.5 * np.cos(a))  # blunt tail, sharp nose
    c, s = math.cos(psi), math.sin(psi)
    return x + c * bx - s * by, y + s * bx + c * by, np.full_like(a, z)


def frame_times(t0: float, t1: float, fps: float, speed: float) -> np.ndarray:
    """The simulated time of every frame: from t0 to t1 by ``speed / fps``, t1 included."""
    if not (fps > 0 and math.isfinite(fps)):
        raise InputError(f"--fps must be a positive whole number, not {fps!r}")
    if not (speed > 0 and math.isfinite(speed)):
        raise InputError(f"--speed must be a positive number, not {speed!r}")
    n = int(math.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    if n > MAX_FRAMES:
        raise InputError(
            f"{n} frames (run of {t1 - t0:g} s at --fps {fps:g} --speed {speed:g}) is more "
            f"than {MAX_FRAMES}: raise --speed or lower --fps"
        )
    times = t0 + np.arange(n) * speed / fps
    return np.append(times, t1) if times[-1] < t1 - 1e-9 else times


def animate(
    runs: dict[str, pd.DataFrame],
    out: Path,
    fps: int = 20,
    speed: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    stop_token=None,
) -> Path:
    """Write the animation of ``runs`` (label -> table of :func:`read_run`) to ``out``
    (.gif or .mp4), one column per run; return ``out``. Once ``stop_token`` is set the
    next frame ends it: nothing is written."""
    from matplotlib import animation

    out = Path(out)
    writer_name = WRITERS.get(out.suffix.lower())
    if writer_name is None:
        raise InputError(f"--out {out}: give a .gif or .mp4 file")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot write {out}: {exc.strerror or exc}") from None
    first = next(iter(runs.values()))
    times = frame_times(float(first.time.iloc[0]), float(first.time.iloc[-1]), fps, speed)
    fig = plt.figure(figsize=(5.2 * len(runs), 7.5))
    grid = fig.add_gridspec(2, len(runs), height_ratios=(2.2, 1.0))
    readout = fig.suptitle("")
    updates = [_column(fig, grid, i, label, df) for i, (label, df) in enumerate(runs.items())]

    def draw(k: int):
        if stop_token:
            raise CosimError(f"animation interrupted at frame {k + 1} of {len(times)}")
        t = times[k]
        readout.set_text(f"t = {t:6.2f} s")
        for update in updates:
            update(t)
        if progress is not None:
            progress(k + 1, len(times))
        return []

    movie = animation.FuncAnimation(
        fig, draw, frames=len(times), init_func=lambda: [], blit=False, repeat=False
    )
    if writer_name == "ffmpeg":
        import imageio_ffmpeg

        plt.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        writer: animation.AbstractMovieWriter = animation.FFMpegWriter(fps=fps)
    else:
        writer = animation.PillowWriter(fps=fps)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    try:
        movie.save(tmp, writer=writer)
        tmp.replace(out)  # a killed run leaves no half-written video under the name
    except (OSError, subprocess.CalledProcessError) as exc:
        raise InputError(f"cannot write {out}: {getattr(exc, 'strerror', None) or exc}") from None
    finally:
        with contextlib.suppress(OSError):  # its folder may be what could not be made
            tmp.unlink(missing_ok=True)
        plt.close(fig)
    return out


def _column(fig, grid, i: int, label: str, df: pd.DataFrame) -> Callable[[float], None]:
    """Draw run ``df``'s column ``i``; return what moves it to a time."""
    colour = style(label, i)["color"]
    space = fig.add_subplot(grid[0, i], projection="3d")
    space.plot(df.x_d, df.y_d, df.z_d, color="black", linestyle="--", linewidth=0.8,
               label="reference")  # fmt: skip
    pad = 0.5
    for setter, cols in (
        (space.set_xlim, ("x", "x_d")),
        (space.set_ylim, ("y", "y_d")),
        (space.set_zlim, ("z", "z_d")),
    ):
        low = min(float(df[c].min()) for c in cols) - pad
        high = max(float(df[c].max()) for c in cols) + pad
        setter(low, high)
    space.set_xlabel("x [m]")
    space.set_ylabel("y [m]")
    space.set_zlabel("z [m]")
    space.set_title(label)
    (trail,) = space.plot([], [], [], color=colour, linewidth=1.2, label=f"{label} path")
    (body,) = space.plot([], [], [], color=colour, linewidth=2.0)
    space.legend(fontsize="small", loc="upper left")
    thrust = fig.add_subplot(grid[1, i])
    for limit in (-1.0, 1.0):
        thrust.axhline(limit, color="black", linewidth=0.8, linestyle="--",
                       label="±1 limit" if limit > 0 else None)  # fmt: skip
    lines = [thrust.plot([], [], linewidth=1.0, label=name)[0] for name in THRUSTS]
    thrust.set_xlim(float(df.time.iloc[0]), float(df.time.iloc[-1]))
    peak = max(1.2, float(np.nanmax(np.abs(df[list(THRUSTS)].to_numpy()))) * 1.05)
    thrust.set_ylim(-peak, peak)
    thrust.set_xlabel("time [s]")
    thrust.set_ylabel("thrust demand [1]")
    thrust.legend(fontsize="x-small", ncol=5, loc="lower left")
    events = _events(df)
    for _name, at, _until in events:
        thrust.axvline(at, color="tab:red", linewidth=0.9, linestyle="-.")
    active = thrust.text(0.99, 0.97, "", transform=thrust.transAxes, ha="right", va="top",
                         fontsize=8, color="tab:red")  # fmt: skip
    t = df.time.to_numpy()
    xs, ys, zs, psis = (df[c].to_numpy() for c in ("x", "y", "z", "psi"))
    demands = [df[name].to_numpy() for name in THRUSTS]

    def update(now: float) -> None:
        k = int(np.searchsorted(t, now + 1e-9, side="right"))
        trail.set_data_3d(xs[:k], ys[:k], zs[:k])
        j = max(k - 1, 0)
        body.set_data_3d(*hull(xs[j], ys[j], zs[j], psis[j]))
        for line, values in zip(lines, demands):
            line.set_data(t[:k], values[:k])
        on = [n for n, at, until in events if at <= now and (until is None or now < until)]
        active.set_text(", ".join(on))

    return update


def _events(df: pd.DataFrame) -> list[tuple[str, float, float | None]]:
    """The run's events as (name, applied at, restored at or None)."""
    return [(name, at, until) for (name, at), until in events_of({"": df}).items()]


def animate_files(
    paths: list[Path], out: Path, fps: int, speed: float, progress=None, stop_token=None
) -> Path:
    """:func:`animate` of the run files ``paths`` (CSV or Parquet), labelled by controller."""
    runs = {}
    for path in paths:
        table = read_run(path)
        label = str(table.attrs.get("controller") or Path(path).stem)
        runs[label if label not in runs else f"{label} ({Path(path).stem})"] = table
    return animate(runs, out, fps, speed, progress, stop_token)
