"""Natural vs evolved comparisons and the Figs. 10-11 bars."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.evolve import compare_patterns, compare_runs, cosine_similarity, pearson_r, plot_natural_vs_evolved, quadriceps_share


def test_similarity_measures_have_known_values():
    a = np.array([1.0, 0, 0, 0, 0, 0, 0])
    b = np.array([1.0, 1, 0, 0, 0, 0, 0])
    assert cosine_similarity(a, b) == pytest.approx(1 / np.sqrt(2))
    assert cosine_similarity(a, 3 * a) == pytest.approx(1.0)
    assert pearson_r(b, 2 * b + 0.1) == pytest.approx(1.0)
    assert pearson_r(b, 1 - b) == pytest.approx(-1.0)
    assert np.isnan(pearson_r(np.ones(7), b))


def test_quadriceps_share(natural):
    assert quadriceps_share(natural) == pytest.approx(2.5 / natural.sum())
    assert quadriceps_share(np.array([[0, 0, 0, 1, 1, 0, 0], [1, 1, 1, 0, 0, 0, 1.0]])) == pytest.approx([0.0, 0.75])


def test_compare_patterns_reports_differences_and_dominance(natural):
    evolved = natural.copy()
    evolved[3] = 0.6
    out = compare_patterns(natural, evolved, natural_torque_nm=150.0, evolved_torque_nm=149.0)
    assert out["difference"]["ST"] == pytest.approx(0.5)
    assert out["difference"]["VL"] == 0.0
    assert out["mean_absolute_difference"] == pytest.approx(0.5 / 7)
    assert out["quadriceps_dominant"] == {"natural": True, "evolved": True}
    runs = compare_runs(natural, np.vstack([natural, evolved]))
    assert runs["cosine"][0] == pytest.approx(1.0) and runs["n_runs"] == 2
    assert runs["evolved_std"]["ST"] == pytest.approx(0.25)


def test_figure_has_one_bar_per_muscle_and_pattern_with_the_torques(natural, tmp_path):
    evolved = np.vstack([natural[::-1], natural * 0.5])
    fig = plot_natural_vs_evolved(natural, evolved, natural_torque_nm=150.0, evolved_torque_nm=[149.5, 151.2], title="p1, 60 deg")
    ax = fig.axes[0]
    heights = [p.get_height() for p in ax.patches]
    assert len(heights) == 21
    assert heights[:7] == pytest.approx(natural)
    assert heights[7:14] == pytest.approx(natural[::-1])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "natural (150.0 N·m)" in labels[0] and "151.2 N·m" in labels[2]
    fig.savefig(tmp_path / "bars.png")
    assert (tmp_path / "bars.png").stat().st_size > 1000


def test_knee_muscle_share_leaves_ta_out(natural):
    from synergysim.evolve.compare import KNEE_MUSCLES

    with_ta = natural.copy()
    with_ta[6] = 1.0  # the max-gene rule's free gene
    assert quadriceps_share(with_ta) == pytest.approx(2.5 / (natural[:6].sum() + 1.0))
    assert quadriceps_share(with_ta, over=KNEE_MUSCLES) == pytest.approx(2.5 / natural[:6].sum())
    out = compare_patterns(natural, with_ta)
    assert out["quadriceps_share_knee_muscles"]["evolved"] == pytest.approx(out["quadriceps_share_knee_muscles"]["natural"])
    assert out["quadriceps_share"]["evolved"] < out["quadriceps_share"]["natural"]
    assert np.isnan(quadriceps_share(np.r_[np.zeros(6), 1.0], over=KNEE_MUSCLES))
