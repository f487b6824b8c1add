"""Rendering: the one-line diagram of the case with the recent trajectories.

Left: the network, laid out as a tree grown from the infinite bus (or, without one, from the
first machine's bus): the depth of a bus is its x position, leaves are stacked in depth-first
order and a parent sits at the mean height of its children. Buses are coloured by their
voltage magnitude (0.5 pu red ... 1.1 pu green), open lines are dashed grey, a bus under fault
carries a red star, every DG is a square at its terminal bus (green: connected, red:
disconnected) labelled with its agent id. Right: the agents' terminal voltages and speed
deviations over the last 2 s. Drawn with matplotlib's Agg backend into an RGB array (height
360, width 720 pixels); the figure is built once per environment and only its data change
from frame to frame.

``render_mode="rgb_array"`` returns that array; ``render_mode="human"`` shows it in a
matplotlib window (:func:`show_frame`: one pyplot figure per environment, the image updated
in place, ``1 / render_fps`` s of event loop per frame). Headless, that is on Linux without
``DISPLAY`` or ``WAYLAND_DISPLAY``, or when pyplot's backend is non-interactive
(``MPLBACKEND=Agg``, or matplotlib's own fallback to Agg), no window is opened: the frame is
drawn and not shown, without error or warning.
"""

from __future__ import annotations

import os
import sys

import numpy as np

FIG_SIZE, DPI = (9.0, 4.5), 80
V_RANGE = (0.5, 1.1)


def tree_layout(system) -> np.ndarray:
    """Bus coordinates ``(nb, 2)`` of a radial drawing of ``system``'s network (module docstring)."""
    net = system.net
    adj = {i: [] for i in range(net.nb)}
    for f, t in zip(net.line_from, net.line_to):
        adj[int(f)].append(int(t))
        adj[int(t)].append(int(f))
    roots = [int(b) for b in system.infinite_bus] or [int(system.gen_bus[0])]
    pos = np.zeros((net.nb, 2))
    seen = set()
    next_y = [0.0]

    def place(node, depth):
        seen.add(node)
        kids = [k for k in sorted(adj[node], key=lambda j: str(net.bus_ids[j])) if k not in seen]
        seen.update(kids)
        ys = [place(k, depth + 1) for k in kids]
        if ys:
            y = float(np.mean(ys))
        else:
            y = next_y[0]
            next_y[0] += 1.0
        pos[node] = (depth, y)
        return y

    for r in roots + list(range(net.nb)):
        if r not in seen:
            place(r, 0)
    return pos


class _Scene:
    """The persistent figure of one environment and the artists each frame updates."""

    def __init__(self, core, title: str):
        from matplotlib import colormaps, colors
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        system = core.system0
        net = system.net
        self.pos = pos = tree_layout(system)
        self.fig = fig = Figure(figsize=FIG_SIZE, dpi=DPI)
        FigureCanvasAgg(fig)
        # the diagram and its colourbar on the left, the traces on the right, with room between
        # them for the colourbar's tick labels and the traces' y-axis labels
        left = fig.add_gridspec(1, 2, width_ratios=(1.0, 0.035), wspace=0.02, left=0.02, right=0.575, top=0.88,
                                bottom=0.11)
        right = fig.add_gridspec(2, 1, hspace=0.35, left=0.675, right=0.98, top=0.88, bottom=0.11)
        ax = fig.add_subplot(left[0, 0])
        self.lines = [ax.plot(pos[[f, t], 0], pos[[f, t], 1], color="0.2", lw=1.2, zorder=1)[0]
                      for f, t in zip(net.line_from, net.line_to)]
        norm = colors.Normalize(*V_RANGE)
        self.buses = ax.scatter(pos[:, 0], pos[:, 1], c=np.ones(net.nb), cmap=colormaps["RdYlGn"], norm=norm, s=28,
                                edgecolors="k", linewidths=0.4, zorder=2)
        self.fault = ax.scatter([], [], marker="*", s=260, color="red", edgecolors="k", zorder=4)
        dg = pos[system.gen_bus[core.machine_slots]]
        self.dgs = ax.scatter(dg[:, 0], dg[:, 1], marker="s", s=110, color="tab:green", edgecolors="k", zorder=3)
        for agent, p in zip(core.agents, dg):
            ax.annotate(agent, p, xytext=(6, 6), textcoords="offset points", fontsize=8, weight="bold")
        ax.margins(0.08)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("bus voltage (pu)", fontsize=9)
        self.cbar = fig.colorbar(self.buses, cax=fig.add_subplot(left[0, 1]))
        self.cbar.ax.tick_params(labelsize=7)
        self.title = fig.suptitle("", fontsize=9)
        self.name = title
        self.av = fig.add_subplot(right[0, 0])
        self.aw = fig.add_subplot(right[1, 0], sharex=self.av)
        self.vt = [self.av.plot([], [], lw=1.2, label=a)[0] for a in core.agents]
        self.dw = [self.aw.plot([], [], lw=1.2, label=a)[0] for a in core.agents]
        self.av.set_ylabel("Vt (pu)", fontsize=8)
        self.aw.set_ylabel("speed dev. (%)", fontsize=8)
        self.aw.set_xlabel("t (s)", fontsize=8)
        for axx in (self.av, self.aw):
            axx.tick_params(labelsize=7)
            axx.grid(alpha=0.3)
        self.av.tick_params(labelbottom=False)
        self.av.legend(fontsize=7, loc="lower right")

    def draw(self, core, slot: int, history: list) -> np.ndarray:
        sim = core.entry[slot].sim
        cond = sim._cond[slot]
        for line, on in zip(self.lines, cond.line_on):
            line.set_color("0.2" if on else "0.7")
            line.set_linestyle("-" if on else "--")
        vmag = np.abs(core.vbus[slot]) if core.record_all else np.ones(len(self.pos))
        self.buses.set_array(vmag)
        faulted = [i for i, _, _ in cond.faults]
        self.fault.set_offsets(self.pos[faulted] if faulted else np.zeros((0, 2)))
        self.dgs.set_facecolors(["tab:green" if c else "tab:red" for c in core.connected[slot]])
        t = core.steps[slot] * core.cfg.control_interval
        scn = core.scenario[slot]
        self.title.set_text(f"{self.name}  t = {t:5.2f} s  {scn.id if scn else ''}  [{core.verdict[slot]}]")
        if history:
            ts = np.array([h[0] for h in history])
            vt = np.array([h[1] for h in history])
            w = 100.0 * (np.array([h[2] for h in history]) - 1.0)
            for a in range(core.A):
                self.vt[a].set_data(ts, vt[:, a])
                self.dw[a].set_data(ts, w[:, a])
            for axx, y in ((self.av, vt), (self.aw, w)):
                lo, hi = float(np.nanmin(y)), float(np.nanmax(y))
                pad = max(0.05 * (hi - lo), 1e-3)
                axx.set_xlim(ts[0], max(ts[-1], ts[0] + core.cfg.control_interval))
                axx.set_ylim(lo - pad, hi + pad)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()


def render_frame(core, slot: int, history: list, title: str = "") -> np.ndarray:
    """RGB array ``(H, W, 3)`` uint8 of slot ``slot`` of ``core`` (module docstring).

    ``history``: ``[(t s, vt pu (A,), omega pu (A,), connected (A,)), ...]`` oldest first.
    """
    scene = getattr(core, "_render_scene", None)
    if scene is None:
        scene = core._render_scene = _Scene(core, title)
    return scene.draw(core, slot, history)


def headless() -> bool:
    """True when no window can be shown: Linux without ``DISPLAY`` and ``WAYLAND_DISPLAY``."""
    return sys.platform.startswith("linux") and not os.environ.get("DISPLAY") \
        and not os.environ.get("WAYLAND_DISPLAY")


def interactive_backend() -> bool:
    """True when pyplot's backend (resolved now, matplotlib's headless fallback included) can show windows."""
    import matplotlib
    import matplotlib.pyplot  # noqa: F401  (resolves the backend)
    from matplotlib.backends import BackendFilter, backend_registry

    return matplotlib.get_backend().lower() not in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)


def can_show() -> bool:
    """Whether ``render_mode="human"`` opens a window here (module docstring)."""
    return not headless() and interactive_backend()


class _Window:
    """The pyplot window of ``render_mode="human"``: one image, updated in place."""

    def __init__(self, frame: np.ndarray):
        import matplotlib.pyplot as plt

        h, w = frame.shape[:2]
        self.fig = plt.figure(figsize=(w / DPI, h / DPI), dpi=DPI)
        ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        self.image = ax.imshow(frame, interpolation="nearest")
        self.interactive = interactive_backend()
        if self.interactive:
            plt.show(block=False)

    def show(self, frame: np.ndarray, fps: float) -> None:
        """Display ``frame`` and run the window's event loop for ``1 / fps`` s."""
        self.image.set_data(frame)
        if self.interactive:
            self.fig.canvas.draw_idle()
            self.fig.canvas.start_event_loop(1.0 / fps)
        else:
            self.fig.canvas.draw()


def show_frame(core, frame: np.ndarray, fps: float) -> None:
    """Show ``frame`` (an RGB array of :func:`render_frame`) in ``core``'s window, opened at the
    first call when :func:`can_show` (else nothing is shown)."""
    window = getattr(core, "_render_window", None)
    if window is None:
        if not can_show():
            return
        window = core._render_window = _Window(frame)
    window.show(frame, fps)


def close_figures(env) -> None:
    """Drop the figure an environment rendered into and close its window (if any)."""
    core = getattr(env, "core", None)
    if core is None:
        return
    if getattr(core, "_render_scene", None) is not None:
        core._render_scene.fig.clear()
        core._render_scene = None
    if getattr(core, "_render_window", None) is not None:
        import matplotlib.pyplot as plt

        plt.close(core._render_window.fig)
        core._render_window = None
