"""Figures of the report: Fig. 3 from the runs' metrics, and the command behind a figure.

matplotlib (Agg) is imported only when a figure is drawn, so reading results needs no
plotting stack.
"""

from __future__ import annotations

from pathlib import Path

from pccl_agent.research.grids import METHOD_LABEL
from pccl_agent.research.run_stats import Run, learning_curves


def plot_fig3(by_cell: dict[tuple[str, str], list[Run]], path: Path, title: str) -> None:
    """Fig. 3: accumulated env steps and evaluation success vs epoch, dense and sparse."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    colors = {"ddpg": "tab:blue", "pccl": "tab:red"}
    for col, reward in enumerate(("dense", "sparse")):
        for row, (column, label) in enumerate((("env_steps", "accumulated env steps"),
                                               ("eval_success", "evaluation success at e_m"))):
            ax = axes[row][col]
            for method in ("ddpg", "pccl"):
                # finished runs only, as in the tables: a running one would cut the curves
                runs = [r for r in by_cell.get((reward, method), []) if r.complete]
                if not runs:
                    continue
                epochs, values = learning_curves(runs, column)
                if not epochs:
                    continue
                v = np.asarray(values)
                if column == "env_steps":  # the paper records it every 10 epochs
                    keep = [i for i, e in enumerate(epochs) if e % 10 == 0] or list(
                        range(len(epochs)))
                    epochs, v = [epochs[i] for i in keep], v[keep]
                mean = v.mean(axis=1)
                std = v.std(axis=1, ddof=1) if v.shape[1] > 1 else np.zeros_like(mean)
                ax.plot(epochs, mean, color=colors[method],
                        label=f"{METHOD_LABEL[method]} (n={v.shape[1]})")
                low, high = mean - std, mean + std
                if column == "eval_success":  # a rate: the band must not leave [0, 1]
                    low, high = np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)
                ax.fill_between(epochs, low, high, color=colors[method],
                                alpha=0.2, linewidth=0)
                if method == "pccl":
                    decay = int(runs[0].config["curriculum"]["decay_epochs"])
                    ax.axvline(decay, color="grey", linestyle="--", linewidth=1)
            ax.set_title(f"{label}, {reward} reward{_final_epsilon(by_cell, reward)}")
            ax.set_xlabel("epoch")
            ax.grid(alpha=0.3)
            if column == "eval_success":
                ax.set_ylim(-0.02, 1.02)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="best", fontsize=8)
            else:
                ax.text(0.5, 0.5, "no runs in this grid", ha="center", va="center",
                        transform=ax.transAxes, color="grey")
    fig.suptitle(title + "\nband: ± 1 sample SD over the n seeds (n in each legend), success "
                 "clipped to [0, 1]; dashed: the curriculum reaches e_m")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _final_epsilon(by_cell: dict[tuple[str, str], list[Run]], reward: str) -> str:
    """`` (e_m = 0.02)`` from the runs of ``reward``: the precision every success is judged
    at, which a reader needs beside the curve; several values are listed, none gives ''."""
    values = sorted({r.em
                     for method in ("ddpg", "pccl") for r in by_cell.get((reward, method), [])
                     if r.complete})
    return f" (e_m = {', '.join(f'{v:g}' for v in values)})" if values else ""


FIGURE_COMMAND_KEY = "Comment"
"""The PNG text chunk where ``render`` keeps the command that made a figure."""


def figure_command(png: Path) -> str | None:
    """The command ``render`` wrote into ``png``, or None (an older or foreign figure)."""
    from PIL import Image  # matplotlib's own dependency

    try:
        with Image.open(png) as image:
            command = getattr(image, "text", {}).get(FIGURE_COMMAND_KEY)
    except OSError:
        return None
    return command if isinstance(command, str) and command.startswith("python -m ") else None
