"""The control figures' structure (Agg): panels, lines, legends, titles, step drawing, and
that no curve lies hidden under another."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from psychoclick.errors import PsychoclickError  # noqa: E402
from psychoclick.physics import figures  # noqa: E402
from psychoclick.physics.control_experiments import open_loop, run_all  # noqa: E402
from psychoclick.physics.plate import PlateParameters  # noqa: E402

PLATE = PlateParameters()


@pytest.fixture(scope="module")
def experiments():
    return run_all(PLATE)[1]


@pytest.fixture(scope="module")
def plan(experiments):
    return figures.figure_plan(experiments)


def _data_lines(ax):
    """The traces of an axes (not the t = 0 marker, whose x data is constant)."""
    return [ln for ln in ax.get_lines() if np.ptp(np.asarray(ln.get_xdata(), float)) > 0]


def test_plan_overlays_fig_11_and_keeps_every_other_experiment(experiments, plan):
    stems = [p[0] for p in plan]
    assert len(set(stems)) == len(stems)
    assert "reversal" in stems
    assert "reversal_no_finger" not in stems and "reversal_finger" not in stems
    overlay = plan[stems.index("reversal")]
    assert [e.name for e in overlay[1]] == ["reversal_no_finger", "reversal_finger"]
    assert overlay[2] == ["no finger", "finger 0.7 N"]
    covered = [e.name for p in plan for e in p[1]]
    assert sorted(covered) == sorted(e.name for e in experiments)


def test_every_step_figure_has_its_structure(plan):
    for stem, exps, labels, title, xlim in plan:
        fig = figures.draw_experiments(exps, title=title, labels=labels, xlim_ms=xlim)
        try:
            n_exp = len(exps)
            n_modes = 1 if stem.startswith(("open_loop", "closed_loop_resonance")) else 2
            axes = fig.get_axes()
            assert len(axes) == 2 * n_modes, stem
            suptitle = fig.get_suptitle()
            assert suptitle.startswith(title)
            # which plate model and which controller made the figure
            assert "averaged (d,q) model" in suptitle
            controller = "open loop" if stem.startswith("open_loop") else "paper's PI"
            assert controller in suptitle, stem
            if stem == "off_resonance_decoupled":
                assert "decoupling" in suptitle
            if stem == "reversal":
                assert "load compensation" in suptitle
            for ax in axes:
                lines = _data_lines(ax)
                is_u = ax.get_ylabel() == "velocity (m/s)"
                assert is_u or ax.get_ylabel() == "voltage (V)"
                # two components per mode and experiment, plus two set-points on velocities
                assert len(lines) == 2 * n_exp + (2 if is_u else 0), (stem, ax.get_title())
                assert len(ax.get_legend().get_texts()) == len(lines)
                # sampled signals are steps held over the period, not ramps between samples
                assert {ln.get_drawstyle() for ln in lines} == {"steps-post"}
                assert ax.get_title().startswith("a) velocity" if is_u else "b) voltage")
                if xlim is not None:
                    assert ax.get_xlim() == pytest.approx(xlim)
            assert axes[-1].get_xlabel() == "time from step (ms)"
        finally:
            plt.close(fig)


def _coincident(a, b):
    ya, yb = np.asarray(a.get_ydata(), float), np.asarray(b.get_ydata(), float)
    if ya.shape != yb.shape:
        return False
    scale = max(np.ptp(ya), np.ptp(yb), 1e-12)
    return np.mean(np.abs(ya - yb) <= 0.01 * scale) > 0.9


def test_no_curve_hides_another(plan):
    """Two traces that (nearly) coincide are told apart: the one on top is narrower, so the
    one below shows at its edges, and they differ in colour, line style or opacity (a
    set-point is a wide faint band under its trace)."""
    checked = 0
    for stem, exps, labels, title, xlim in plan:
        fig = figures.draw_experiments(exps, title=title, labels=labels, xlim_ms=xlim)
        try:
            for ax in fig.get_axes():
                lines = _data_lines(ax)
                for i, a in enumerate(lines):
                    for b in lines[i + 1:]:
                        if not _coincident(a, b):
                            continue
                        checked += 1
                        below, above = sorted((a, b), key=lambda ln: ln.get_zorder())
                        assert above.get_zorder() > below.get_zorder(), (stem, a.get_label())
                        assert above.get_linewidth() < below.get_linewidth(), (stem, a.get_label())
                        assert (above.get_color(), above.get_linestyle(), above.get_alpha()) != (
                            below.get_color(), below.get_linestyle(), below.get_alpha())
        finally:
            plt.close(fig)
    # the overlay's finger and no-finger velocities coincide (the loop rejects the load)
    assert checked >= 4


def test_reversal_overlay_shows_both_runs_in_each_panel(plan):
    entry = next(p for p in plan if p[0] == "reversal")
    fig = figures.draw_experiments(entry[1], title=entry[3], labels=entry[2], xlim_ms=entry[4])
    try:
        for ax in fig.get_axes():
            texts = [t.get_text() for t in ax.get_legend().get_texts()]
            assert sum("no finger" in t for t in texts) == 2
            assert sum("finger 0.7 N" in t for t in texts) == 2
        # V_Bq and V_Lq are in different panels: the bending and the longitudinal column
        v_bend, v_long = fig.get_axes()[2], fig.get_axes()[3]
        assert v_bend.get_title() == "b) voltage, bending"
        assert v_long.get_title() == "b) voltage, longitudinal"
        assert all("B" in t for t in (ln.get_label() for ln in _data_lines(v_bend)))
        assert all("L" in t for t in (ln.get_label() for ln in _data_lines(v_long)))
    finally:
        plt.close(fig)


def test_the_figure_names_the_carrier_model():
    exp = open_loop(PLATE, 0, fidelity="carrier")
    fig = figures.draw_experiments([exp], title=exp.title)
    try:
        assert "carrier-level model" in fig.get_suptitle()
        assert "open loop (no controller)" in fig.get_suptitle()
    finally:
        plt.close(fig)


def test_an_overlay_needs_one_label_per_experiment_and_the_same_set_points(experiments):
    with pytest.raises(PsychoclickError, match="needs as many labels"):
        figures.draw_experiments(experiments[:2], title="x", labels=["one"])
    by = {e.name: e for e in experiments}
    with pytest.raises(PsychoclickError, match="must share their set-points"):
        figures.draw_experiments([by["off_resonance_coupled"], by["reversal_finger"]],
                                 title="x", labels=["a", "b"])


def test_overlay_of_different_controllers_labels_each(experiments):
    by = {e.name: e for e in experiments}
    pair = [by["reversal_finger"], by["reversal_finger_no_load_compensation"]]
    fig = figures.draw_experiments(pair, title="t", labels=["a", "b"])
    try:
        texts = [t.get_text() for t in fig.get_axes()[1].get_legend().get_texts()]
        assert any("[paper's PI (eqs. 14-15) + decoupling]" in t for t in texts)
        assert any("+ load compensation]" in t for t in texts)
    finally:
        plt.close(fig)


def test_dq_vectors_say_model_and_controller(experiments, tmp_path):
    exp = next(e for e in experiments if e.name == "off_resonance_coupled")
    fig = figures.draw_dq_vectors(exp)
    try:
        assert len(fig.get_axes()) == 2
        assert "averaged (d,q) model" in fig.get_suptitle()
        assert "paper's PI" in fig.get_suptitle()
    finally:
        plt.close(fig)
    path = figures.plot_dq_vectors(exp, tmp_path / "dq.png")
    assert path.stat().st_size > 0


def test_control_command_writes_the_overlaid_fig_11(tmp_path, capsys):
    from psychoclick.cli.main import main

    assert main(["control", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "reversal.png" in names
    assert "reversal_finger.png" not in names and "reversal_no_finger.png" not in names
    assert names == sorted([f"{stem}.png" for stem, *_ in figures.figure_plan(run_all(PLATE)[1])]
                           + ["dq_vectors.png", "metrics.json"])
    assert f"wrote {len(names) - 1} figures" in capsys.readouterr().out
