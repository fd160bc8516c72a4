"""The paper's Figs. 10-11: natural vs evolved activation per muscle, with the torque each makes."""

from __future__ import annotations

import numpy as np

from synergysim.recording import CANONICAL_MUSCLES


def plot_natural_vs_evolved(
    natural,
    evolved,
    *,
    natural_torque_nm: float,
    evolved_torque_nm,
    title: str | None = None,
    ax=None,
):
    """Grouped bars: the natural pattern and one or more evolved patterns, per muscle.

    Parameters
    ----------
    natural : array of shape (7,)
        CANONICAL_MUSCLES order, activations in [0, 1].
    evolved : array of shape (7,) or (n_runs, 7)
    natural_torque_nm : float
        Knee torque of the natural pattern (N·m), shown in the legend.
    evolved_torque_nm : float or sequence of float
        Knee torque of each evolved pattern (N·m).
    title : str, optional
        E.g. ``"subject p1, 60 deg"``.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib
    from matplotlib.figure import Figure

    natural = np.asarray(natural, dtype=float)
    E = np.atleast_2d(np.asarray(evolved, dtype=float))
    torques = np.atleast_1d(np.asarray(evolved_torque_nm, dtype=float))
    if ax is None:
        fig = Figure(figsize=(7.0, 3.6))  # no pyplot: no GUI backend, nothing global
        ax = fig.subplots()
    else:
        fig = ax.figure
    n_bars = 1 + len(E)
    width = 0.8 / n_bars
    x = np.arange(len(CANONICAL_MUSCLES))
    ax.bar(x - 0.4 + width / 2, natural, width, color="0.35", label=f"natural ({natural_torque_nm:.1f} N·m)")
    colours = matplotlib.colormaps["viridis"](np.linspace(0.25, 0.85, len(E)))
    for j, (pattern, torque) in enumerate(zip(E, np.broadcast_to(torques, (len(E),)))):
        label = f"evolved ({torque:.1f} N·m)" if len(E) == 1 else f"evolved {j + 1} ({torque:.1f} N·m)"
        ax.bar(x - 0.4 + width * (j + 1.5), pattern, width, color=colours[j], label=label)
    ax.set_xticks(x, CANONICAL_MUSCLES)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("activation")
    ax.set_xlabel("muscle")
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small", frameon=False)
    fig.tight_layout()
    return fig
