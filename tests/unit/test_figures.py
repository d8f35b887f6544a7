"""Fig. 3 as a reader sees it, drawn from committed run records: the final epsilon in every
panel's title, success bands inside [0, 1], and the band's meaning and n stated."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from pccl_agent.research.figures import plot_fig3
from pccl_agent.research.run_stats import _load_run as load_run

RECORDS = Path(__file__).resolve().parents[2] / "docs" / "results" / "runs"
GRID = "paper-precise-v2-1500ep"


@pytest.fixture(scope="module")
def drawn(tmp_path_factory: pytest.TempPathFactory) -> matplotlib.figure.Figure:
    """Fig. 3 of three seeds of the precise grid's sparse cells (their DDPG band, mean - 1 SD,
    reaches -0.16 unclipped), kept open for inspection."""
    by_cell = {}
    for method in ("ddpg", "pccl"):
        by_cell[("sparse", method)] = [load_run(RECORDS / GRID / f"sparse-{method}-s{s}")
                                       for s in range(3)]
    kept: list = []
    out = tmp_path_factory.mktemp("fig3") / "fig3.png"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(plt, "close", kept.append)
        plot_fig3(by_cell, out, f"{GRID}: 1500 epochs, seeds [0, 1, 2]")
    assert out.stat().st_size > 10_000
    return kept[0]


def test_titles_name_the_final_epsilon_and_the_band(drawn) -> None:
    sparse = [ax for ax in drawn.axes if "sparse" in ax.get_title()]
    assert len(sparse) == 2
    assert all(ax.get_title().endswith("(e_m = 0.02)") for ax in sparse)
    dense = [ax for ax in drawn.axes if "dense" in ax.get_title()]
    assert all("e_m =" not in ax.get_title() for ax in dense)  # no runs, no value to state
    suptitle = drawn._suptitle.get_text()
    assert "1 sample SD over the n seeds" in suptitle and "clipped to [0, 1]" in suptitle
    legend = [t.get_text() for ax in sparse for t in ax.get_legend().get_texts()]
    assert legend and all(text.endswith("(n=3)") for text in legend)


def test_success_bands_stay_inside_zero_one(drawn) -> None:
    success = next(ax for ax in drawn.axes if ax.get_title().startswith("evaluation success")
                   and "sparse" in ax.get_title())
    bands = [c for c in success.collections if len(c.get_paths())]
    assert len(bands) == 2
    for band in bands:
        y = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
        assert y.min() >= 0.0 and y.max() <= 1.0
