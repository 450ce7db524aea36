"""Figures 2-7 of the paper from results (never re-runs anything)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from slidingmode.io import atomic_path  # noqa: E402

FIGURES = {
    "fig2": ("Position tracking", "q", "$q_{%d}$ (rad)", True),
    "fig3": ("Velocity tracking", "qd", r"$\dot q_{%d}$ (rad/s)", True),
    "fig4": ("Position tracking errors", "e", "$e_{%d}$ (rad)", False),
    "fig5": ("Velocity tracking errors", "edot", r"$\dot e_{%d}$ (rad/s)", False),
    "fig6": ("Control torques", "tau", r"$\tau_{%d}$ (N m)", False),
    "fig7": ("Sliding manifolds", "s", "$s_{%d}$", False),
}


def figure(run, key: str, controllers: list[str] | None = None):
    """Draw one of the paper's Figs 2-7; returns ``(fig, axes)``."""
    title, name, ylabel, with_ref = FIGURES[key]
    ids = controllers or list(run.results)
    first = run.results[ids[0]]
    n = first.n_joints
    events = [e.time for e in run.scenario.plant.events]
    fig, axes = plt.subplots(n, 1, figsize=(7.0, 2.6 * n), sharex=True, constrained_layout=True)
    axes = [axes] if n == 1 else list(axes)
    for j, ax in enumerate(axes):
        if with_ref:
            ref = first.q_ref if name == "q" else first.qd_ref
            ax.plot(first.t, ref[:, j], "k--", lw=1.2, label="reference")
        for cid in ids:
            r = run.results[cid]
            ax.plot(r.t, getattr(r, name)[:, j], lw=0.9, label=r.config.get("label", cid))
        for te in events:
            ax.axvline(te, color="0.5", ls=":", lw=1)
        ax.set_ylabel(ylabel % (j + 1))
        ax.grid(alpha=0.3)
        if events and not with_ref:
            # inset: the response to the first event (the load step), where the paper's detail is
            te = events[0]
            ins = ax.inset_axes([0.55, 0.45, 0.42, 0.5])
            for cid in ids:
                r = run.results[cid]
                m = (r.t >= te - 0.2) & (r.t <= te + 2.0)
                ins.plot(r.t[m], getattr(r, name)[m, j], lw=0.8)
            ins.axvline(te, color="0.5", ls=":", lw=1)
            ins.tick_params(labelsize=7)
            ins.set_title(f"after t = {te:g} s", fontsize=7)
    axes[0].set_title(f"{title} ({run.scenario.name})")
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("t (s)")
    return fig, axes


def paper_figures(run, out: str | Path, controllers: list[str] | None = None) -> dict[str, Path]:
    out = Path(out)
    paths = {}
    for key in FIGURES:
        fig, _ = figure(run, key, controllers)
        for ext in ("png", "pdf"):
            p = out / f"{key}.{ext}"
            with atomic_path(p) as tmp:
                fig.savefig(tmp, format=ext, dpi=150)
            paths[f"{key}.{ext}"] = p
        plt.close(fig)
    return paths
