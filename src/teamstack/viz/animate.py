"""Animation of a simulation result (GIF via pillow, MP4 via imageio-ffmpeg).

Each frame shows the robots (oriented triangles at the axle centre when the
heading is known, dots otherwise) with their names, the trail of each
controlled point, obstacles at their current positions with their safety
circles, what each task acts on while it is switched on (targets, circles,
avoidance links, centroid; in the task's colour, the figures' colours), a
legend beside the map and the time (:class:`_Renderer`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon

from ..errors import InvalidArgumentError, TeamstackError
from ..results.output import check_output_file, output_file
from ..scenario.registry import kind_flag
from .plots import _OBSTACLE_COLOR, _PATH_COLOR, _as_result, _scenario_task, map_extent, robot_linestyles, task_colors

__all__ = ["animate_result", "frame_indices", "VIDEO_EXTRA"]

#: what to install for MP4 output: the package's ``video`` extra (imageio and
#: imageio-ffmpeg, which ships an ffmpeg binary)
VIDEO_EXTRA = "teamstack[video]"

_SIZE_IN = 6.4  # inches; at 100 dpi -> 960x640 px (multiples of 16, as video codecs like)
_WIDTH_IN = 9.6  # the map (square) and the legend beside it
_DPI = 100


def frame_indices(t: np.ndarray, fps: float, max_frames: int) -> np.ndarray:
    """Sample indices of the frames: real time at ``fps`` when that needs at
    most ``max_frames`` frames (and no more than there are samples), else
    ``max_frames`` frames evenly spread over the run (faster than real time)."""
    K = len(t)
    duration = float(t[-1] - t[0])
    n = int(min(max_frames, K, math.floor(duration * fps) + 1))
    n = max(n, 1)
    times = np.linspace(t[0], t[-1], n)
    idx = np.searchsorted(t, times, side="left")
    idx = np.clip(idx, 0, K - 1)
    # the nearest of the two neighbours
    prev = np.clip(idx - 1, 0, K - 1)
    use_prev = np.abs(t[prev] - times) < np.abs(t[idx] - times)
    idx = np.where(use_prev, prev, idx)
    return np.unique(idx)


def _triangle(x: float, y: float, theta: float, size: float) -> np.ndarray:
    local = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + [x, y]


def animate_result(
    result_or_dir: Any,
    out_path: Union[str, os.PathLike],
    fps: float = 20,
    max_frames: int = 300,
    progress: Optional[Callable[[float], Any]] = None,
) -> Path:
    """Write an animation of a result and return its path.

    ``out_path`` ending in ``.gif`` writes a GIF (pillow); ending in ``.mp4``
    writes an H.264 video, which needs ``imageio`` and ``imageio-ffmpeg``.
    Playback is real time at ``fps`` unless that would need more than
    ``max_frames`` frames, in which case the run is sped up.
    ``progress``, if given, is called with the fraction of frames drawn.
    The file is written to a temporary sibling and renamed when complete
    (:func:`teamstack.results.output.output_file`): ``out_path`` may be new
    or an animation teamstack wrote, never a file of the user's.
    """
    out = Path(out_path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InvalidArgumentError(f"{out}: unknown animation format {out.suffix or '(none)'!r}; "
                                   "valid: .gif, .mp4")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"fps: expected a positive number, got {fps!r}") from None
    if not (fps > 0 and math.isfinite(fps)):
        raise InvalidArgumentError(f"fps: expected a positive number, got {fps}")
    if int(max_frames) < 1:
        raise InvalidArgumentError(f"max_frames: expected at least 1, got {max_frames}")
    if suffix == ".mp4":
        try:
            import imageio.v2 as imageio  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise TeamstackError(
                f"writing .mp4 needs imageio and imageio-ffmpeg: pip install '{VIDEO_EXTRA}' "
                "(or write a .gif instead)"
            ) from None

    check_output_file(out)  # refuse a user's file before the (long) rendering
    result, _ = _as_result(result_or_dir)

    frames = _Renderer(result)
    indices = frame_indices(result.t, fps, int(max_frames))
    with output_file(out) as tmp:
        if suffix == ".gif":
            _write_gif(frames, indices, tmp, fps, progress)
        else:
            _write_mp4(frames, indices, tmp, fps, progress)
    return out


def _write_gif(frames: "_Renderer", indices: np.ndarray, path: Path, fps: float, progress: Any) -> None:
    from PIL import Image

    # One palette for every frame (no colour flicker between frames), from the
    # last frame (all trails), a few spread over the run and the frame where
    # each task is most active (its artists at full colour).
    mediancut = getattr(Image, "Quantize", Image).MEDIANCUT  # enum since Pillow 9.1
    no_dither = getattr(Image, "Dither", Image).NONE
    picks = [int(indices[-1])] + [int(indices[j]) for j in np.linspace(0, len(indices) - 1, 4).round().astype(int)]
    act = frames.r.activation
    if act.size:
        picks += [int(indices[np.argmin(np.abs(indices - int(np.argmax(act[:, i]))))]) for i in range(act.shape[1])]
    picks = list(dict.fromkeys(picks))[:12]
    sample = np.concatenate([frames.render(k) for k in picks], axis=0)
    ref = Image.fromarray(sample).quantize(colors=255, method=mediancut)
    images: List[Any] = []
    for n, k in enumerate(indices, 1):
        img = Image.fromarray(frames.render(int(k)))
        images.append(img.quantize(palette=ref, dither=no_dither))
        if progress is not None:
            progress(n / len(indices))
    duration = max(int(round(1000.0 / fps)), 20)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0,
                   optimize=False)


def _write_mp4(frames: "_Renderer", indices: np.ndarray, path: Path, fps: float, progress: Any) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(path, format="FFMPEG", fps=fps, codec="libx264", quality=8,
                            pixelformat="yuv420p") as writer:
        for n, k in enumerate(indices, 1):
            # imageio types get_writer() as its base reader/writer class, which lacks the writers' append_data
            writer.append_data(frames.render(int(k)))  # type: ignore[attr-defined]
            if progress is not None:
                progress(n / len(indices))


_ON = 1e-9  # an activation above this: the task is switched on (shown)


class _Renderer:
    """One figure, updated in place for each frame.

    The map (left) shows the robots with their names, their trails, the
    obstacles with their safety circles and, for every task, what it acts on
    — drawn only while the task is switched on (activation > 0), with an
    opacity that follows the activation through its smooth insertion and
    removal: goal targets, formation circles, the robot–obstacle link of an
    avoidance task, the link of a pair task, the centroid and its target of a
    mean task, the rms spread about the centroid of a variance task, the
    members' polygon of other team tasks. The legend (right)
    names the robots and the tasks in their colours (the figures' colours);
    the entry of a task that is off is greyed out. The time and the number
    of active tasks are in the corner.

    ``task_artists[name]`` holds the artists of a task (for tests and tools).
    """

    def __init__(self, result: Any) -> None:
        self.r = result
        fig = Figure(figsize=(_WIDTH_IN, _SIZE_IN), dpi=_DPI)
        self.canvas = FigureCanvasAgg(fig)
        self.fig = fig
        ax = fig.add_axes((0.075, 0.09, 0.6, 0.84))
        self.ax = ax
        xmin, xmax, ymin, ymax = map_extent(result)
        # square window (equal aspect in a square axes box)
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        half = max(xmax - xmin, ymax - ymin) / 2
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        name = result.scenario.get("name") if isinstance(result.scenario, dict) else None
        ax.set_title(name or "teamstack simulation", fontsize=11)
        self.size = 0.028 * 2 * half
        colors = task_colors(result)
        styles = robot_linestyles(result)
        robot_handles: List[Any] = []

        self.obstacles = []
        for o, oname in enumerate(result.obstacle_names):
            p = result.obstacle_position[0, o]
            dot = Circle(p, 0.25 * self.size, color=_OBSTACLE_COLOR, zorder=3)
            ring = Circle(p, float(result.obstacle_safety[o]), fill=False, ls="--", color=_OBSTACLE_COLOR, lw=1.2,
                          zorder=3)
            ax.add_patch(dot)
            ax.add_patch(ring)
            label = ax.annotate(oname, p, xytext=(5, 5), textcoords="offset points", fontsize=8,
                                color=_OBSTACLE_COLOR, zorder=3)
            self.obstacles.append((dot, ring, label))
        if result.obstacle_names:
            robot_handles.append(Line2D([], [], ls="none", marker="o", ms=5, color=_OBSTACLE_COLOR, label="obstacle"))
            robot_handles.append(Line2D([], [], ls="--", color=_OBSTACLE_COLOR, label="safety distance d_s"))

        self.trails = []
        self.bodies = []
        self.points = []
        self.labels = []
        for rname in result.robot_names:
            (trail,) = ax.plot([], [], color=_PATH_COLOR, ls=styles[rname], lw=1.3, zorder=4)
            body = Polygon(np.zeros((3, 2)), closed=True, fc="0.8", ec="k", lw=0.8, zorder=6)
            ax.add_patch(body)
            (point,) = ax.plot([], [], "o", ms=6, color=_PATH_COLOR, mec="w", mew=0.6, zorder=7)
            label = ax.annotate(rname, (0.0, 0.0), xytext=(6, 6), textcoords="offset points", fontsize=9,
                                fontweight="bold", color="k", zorder=11)
            self.trails.append(trail)
            self.bodies.append(body)
            self.points.append(point)
            self.labels.append(label)
            robot_handles.append(Line2D([], [], color=_PATH_COLOR, ls=styles[rname], lw=1.3,
                                        label=f"{rname} (trail)"))

        # the tasks: artists shown while one of their tasks is on. Circles and
        # targets come from the result's geometry (each with the tasks on it;
        # a circle shared by several tasks is neutral, as in the figures).
        self.task_artists: Dict[str, List[Any]] = {n: [] for n in result.task_names}
        self._shown: List[Tuple[Any, List[int]]] = []  # (artist, indices of the tasks it belongs to)
        self._moving: List[Tuple[Any, str, Any]] = []  # (artist, how it follows the robots, what it follows)
        entries: List[Tuple[Any, List[int]]] = []  # (legend handle, its tasks)
        index = {n: i for i, n in enumerate(result.task_names)}

        def show(artist: Any, owners: List[int]) -> None:
            artist.set_visible(False)
            self._shown.append((artist, owners))
            for i in owners:
                self.task_artists[result.task_names[i]].append(artist)

        g = result.geometry
        for circle in g.get("circles", []):
            owners = [index[n] for n in circle.get("tasks", []) if n in index]
            c = colors[result.task_names[owners[0]]] if len(owners) == 1 else "0.35"
            rad = float(circle["radius"])
            patch = Circle(circle["center"], rad, fill=False, color=c, lw=1.4, zorder=2)
            ax.add_patch(patch)
            show(patch, owners)
            names = ", ".join(result.task_names[i] for i in owners)
            entries.append((Line2D([], [], color=c, lw=1.4, label=f"{names or 'formation'}: circle r = {rad:g} m"),
                            owners))
        for tg in g.get("targets", []):
            owners = [index[tg["task"]]] if tg.get("task") in index else []
            c = colors[tg["task"]] if owners else "0.35"
            p = tg["position"]
            (m,) = ax.plot([p[0]], [p[1]], "o", ms=12, mfc="none", mec=c, mew=2.2, zorder=5)
            show(m, owners)
            entries.append((Line2D([], [], ls="none", marker="o", ms=9, mfc="none", mec=c, mew=2.0,
                                   label=f"{tg.get('task') or tg['robot']}: target"), owners))
        drawn = {i for _, owners in entries for i in owners}
        for i, tname in enumerate(result.task_names):
            if i in drawn:
                continue
            kind, c = result.task_kinds[i], colors[tname]
            members = [result.robot_names.index(rn) for rn in result.task_robots[i]]
            if kind_flag(kind, "centroid"):
                if g.get("mean_target") is not None:
                    m = g["mean_target"]
                    (mt,) = ax.plot([m[0]], [m[1]], "^", ms=12, color=c, mec="k", zorder=8)
                    show(mt, [i])
                (cm,) = ax.plot([], [], "^", ms=8, mfc="none", mec=c, mew=1.8, zorder=8)
                show(cm, [i])
                self._moving.append((cm, "centroid", members))
                handle = Line2D([], [], ls="none", marker="^", ms=9, color=c, mec="k",
                                label=f"{tname}: centroid (open) and target")
            elif kind == "variance" and len(members) > 1:
                patch = Circle((0.0, 0.0), 0.0, fill=False, color=c, lw=1.4, ls="--", zorder=5)
                ax.add_patch(patch)
                show(patch, [i])
                self._moving.append((patch, "spread", members))
                handle = Line2D([], [], color=c, lw=1.4, ls="--", label=f"{tname}: rms spread about the centroid")
            else:
                obstacle = _scenario_task(result, tname).get("obstacle")
                (line,) = ax.plot([], [], color=c, lw=1.6, ls="-", zorder=5, solid_capstyle="round")
                show(line, [i])
                if obstacle in result.obstacle_names and members:
                    self._moving.append((line, "obstacle", (members[0], result.obstacle_names.index(obstacle))))
                    what = f"{result.task_robots[i][0]}–{obstacle} link"
                elif len(members) == 2:
                    self._moving.append((line, "pair", members))
                    what = "link of the pair"
                elif kind == "pair_avoidance":  # a set over several robots: its closest pair
                    self._moving.append((line, "closest", members))
                    what = f"closest pair of {len(members)} robots"
                elif len(members) > 2:
                    self._moving.append((line, "polygon", members))
                    what = f"{kind} of {len(members)} robots"
                else:
                    what = kind  # nothing to draw on the map: the legend entry only
                handle = Line2D([], [], color=c, lw=1.6, label=f"{tname}: {what}")
            entries.append((handle, [i]))

        legend = ax.legend(handles=robot_handles + [h for h, _ in entries], loc="upper left",
                           bbox_to_anchor=(1.03, 1.0), fontsize=8, frameon=False, borderaxespad=0.0,
                           alignment="left", title="robots, tasks (shown while on)", title_fontsize=8.5)
        n = len(robot_handles)
        self._entries = [(text, handle, owners) for text, handle, (_, owners)
                         in zip(legend.get_texts()[n:], legend.legend_handles[n:], entries)]
        self.legend = legend
        self.stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", ha="left", fontsize=10,
                             family="monospace", bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.85),
                             zorder=12)

    def _update_tasks(self, k: int) -> int:
        r = self.r
        a = np.clip(np.nan_to_num(r.activation[k], nan=0.0), 0.0, 1.0)
        for artist, how, ref in self._moving:
            if how == "obstacle":
                j, o = ref
                p, c = r.q[k, j], r.obstacle_position[k, o]
                artist.set_data([p[0], c[0]], [p[1], c[1]])
            elif how == "pair":
                artist.set_data(r.q[k, ref, 0], r.q[k, ref, 1])
            elif how == "closest":
                p = r.q[k, ref]
                d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
                d[np.diag_indices(len(ref))] = np.inf
                i, j = np.unravel_index(np.argmin(d), d.shape)
                artist.set_data(p[[i, j], 0], p[[i, j], 1])
            elif how == "polygon":
                idx = list(ref) + [ref[0]]
                artist.set_data(r.q[k, idx, 0], r.q[k, idx, 1])
            elif how == "centroid":
                cen = r.q[k, ref, :].mean(axis=0)
                artist.set_data([cen[0]], [cen[1]])
            elif how == "spread":  # the circle of radius sqrt(var_x + var_y) about the centroid
                pts = r.q[k, ref, :]
                artist.center = tuple(pts.mean(axis=0))
                artist.set_radius(float(np.sqrt(np.sum(pts.var(axis=0)))))

        def level(owners: List[int]) -> float:  # the largest activation of the artist's tasks
            return float(max((a[i] for i in owners), default=1.0))

        for artist, owners in self._shown:
            v = level(owners)
            artist.set_visible(v > _ON)
            artist.set_alpha(0.25 + 0.75 * v)  # fades in and out with the smooth transition
        for text, handle, owners in self._entries:
            on = level(owners) > _ON
            text.set_alpha(1.0 if on else 0.35)
            if handle is not None:
                handle.set_alpha(1.0 if on else 0.25)
        return int(np.count_nonzero(a > _ON))

    def render(self, k: int) -> np.ndarray:
        r = self.r
        for i in range(r.n_robots):
            self.trails[i].set_data(r.q[: k + 1, i, 0], r.q[: k + 1, i, 1])
            x, y, th = r.pose[k, i]
            qx, qy = r.q[k, i]
            if math.isfinite(th):
                if not (math.isfinite(x) and math.isfinite(y)):
                    x, y = qx, qy
                self.bodies[i].set_xy(_triangle(x, y, th, self.size))
                self.bodies[i].set_visible(True)
                self.points[i].set_markersize(3.5)
            else:
                self.bodies[i].set_visible(False)
                self.points[i].set_markersize(8)
            self.points[i].set_data([qx], [qy])
            self.labels[i].xy = (qx, qy)
        for o, (dot, ring, label) in enumerate(self.obstacles):
            p = r.obstacle_position[k, o]
            dot.center = p
            ring.center = p
            label.xy = (p[0], p[1])
        n_on = self._update_tasks(k)
        self.stamp.set_text(f"t = {r.t[k]:7.2f} s\n{n_on}/{r.n_tasks} tasks on")
        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[:, :, :3])
