"""Figures of simulated trajectories (matplotlib, Agg backend: works without a display)."""

from __future__ import annotations

import numpy as np

from ..atomic import atomic_open


def plot_trajectory(traj, path, scenario: int = 0, title: str = "", buses=()) -> None:
    """Relative rotor angles, speeds and terminal voltages of one scenario, saved as PNG to
    exactly ``path`` (written atomically, parent folders created; no suffix is added)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traj.t
    sync = traj.system.sync_slots
    delta = np.degrees(traj.delta[scenario][:, sync])
    relative = delta.shape[1] > 1
    angle = delta - delta[:, :1] if relative else delta
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    for k, g in enumerate(sync):
        axes[0].plot(t, angle[:, k], label=str(traj.gen_ids[g]))
    for g, gid in enumerate(traj.gen_ids):
        axes[1].plot(t, traj.omega[scenario, :, g], label=str(gid))
        axes[2].plot(t, traj.vt[scenario, :, g], label=f"{gid} terminal")
    for bus in buses:
        axes[2].plot(t, traj.bus_v(bus, scenario), "--", label=f"bus {bus}")
    ref_name = traj.gen_ids[0] if relative else "network frame"
    axes[0].set_ylabel(f"rotor angle rel. to {ref_name} (deg)")
    axes[1].set_ylabel("speed (pu)")
    axes[2].set_ylabel("voltage (pu)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    try:
        with atomic_open(path, "wb") as fh:
            fig.savefig(fh, dpi=110, format="png")
    finally:
        plt.close(fig)
