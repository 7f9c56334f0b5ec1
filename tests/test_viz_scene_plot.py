"""The scene pictures keep their panels readable: a label that falls outside a close-up is clipped rather than
squeezing the layout (a procedural scene's far table once shrank both panels to a few per cent of the figure)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from pathlib import Path  # noqa: E402

from cograsp.runtime.grasping.candidates import sample_grasp_candidates  # noqa: E402
from cograsp.runtime.scene.datasets import load_dataset  # noqa: E402
from cograsp.runtime.viz.scene_plot import situation_figure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_both_panels_of_a_situation_fill_the_figure():
    import matplotlib.pyplot as plt

    # a portrait scene whose other table lies far outside the close-up of the start table
    situation = load_dataset(ROOT / "configs/datasets/procedural.yaml").situation(36)
    fig = situation_figure(situation, sample_grasp_candidates(situation))
    try:
        heights = [ax.get_position().height for ax in fig.axes]
        assert len(heights) == 2 and min(heights) > 0.5, heights
    finally:
        plt.close(fig)


def test_the_rank_picture_tells_top_probabilities_apart():
    from cograsp.runtime.viz.rank_plot import probability_text

    assert [probability_text(p) for p in (0.5, 0.994, 0.9997, 0.99999, 1.0)] == ["0.50", "0.99", "1-3e-04",
                                                                                 "1-1e-05", "1"]
