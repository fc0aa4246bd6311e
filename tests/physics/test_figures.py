"""The control figures' structure (Agg): panels, lines, legends, titles, step drawing, and
that no curve lies hidden under another."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from psychoclick.device.trial_spec import CONTROLLERS  # noqa: E402
from psychoclick.errors import PsychoclickError  # noqa: E402
from psychoclick.physics import figures  # noqa: E402
from psychoclick.physics.control_experiments import open_loop, run_all  # noqa: E402
from psychoclick.physics.plate import PlateParameters  # noqa: E402

PLATE = PlateParameters()


@pytest.fixture(scope="module")
def experiments():
    return run_all(PLATE, controllers=CONTROLLERS)[1]


@pytest.fixture(scope="module")
def plan(experiments):
    return figures.figure_plan(experiments)


def _data_lines(ax):
    """The traces of an axes (not the t = 0 marker, whose x data is constant)."""
    return [ln for ln in ax.get_lines() if np.ptp(np.asarray(ln.get_xdata(), float)) > 0]


def test_plan_puts_the_two_controllers_side_by_side_and_keeps_every_other_experiment(
    experiments, plan
):
    stems = [p[0] for p in plan]
    assert len(set(stems)) == len(stems)
    assert "reversal" in stems and "off_resonance" in stems
    assert not any(s.startswith(("reversal_paper", "reversal_psychoclick", "off_resonance_"))
                   for s in stems)
    _, panels, title, _ = plan[stems.index("reversal")]
    assert [heading for heading, *_ in panels] == ["paper's PI", "psychoclick's controller"]
    assert [[e.name for e in exps] for _, exps, _ in panels] == [
        ["reversal_paper_no_finger", "reversal_paper_finger"],
        ["reversal_psychoclick_no_finger", "reversal_psychoclick_finger"],
    ]
    assert all(labels == ["no finger", "finger 0.7 N"] for *_, labels in panels)
    _, panels, title, _ = plan[stems.index("off_resonance")]
    assert [[e.name for e in exps] for _, exps, _ in panels] == [
        ["off_resonance_paper"], ["off_resonance_psychoclick"]]
    assert "the paper's PI and psychoclick's controller" in title
    covered = [e.name for p in plan for _, exps, _ in p[1] for e in exps]
    assert sorted(covered) == sorted(e.name for e in experiments)


def test_every_step_figure_has_its_structure(plan):
    for stem, panels, title, xlim in plan:
        fig = figures.draw_side_by_side(panels, title=title, xlim_ms=xlim)
        try:
            n_exp = len(panels[0][1])
            n_modes = 1 if stem.startswith(("open_loop", "closed_loop_resonance")) else 2
            axes = fig.get_axes()
            assert len(axes) == 2 * n_modes * len(panels), stem
            suptitle = fig.get_suptitle()
            assert suptitle.startswith(title)
            # which plate model and which controller made the figure
            assert "averaged (d,q) model" in suptitle
            controller = "open loop" if stem.startswith("open_loop") else "paper's PI"
            assert controller in suptitle, stem
            if stem in ("off_resonance", "reversal"):
                # side by side: each column says its controller, the caption what ours adds
                assert "decoupling + load compensation" in suptitle
                headings = {ax.get_title().split(":")[0] for ax in axes}
                assert headings == {"paper's PI", "psychoclick's controller"}, stem
            for ax in axes:
                lines = _data_lines(ax)
                is_u = ax.get_ylabel() == "velocity (m/s)"
                assert is_u or ax.get_ylabel() == "voltage (V)"
                # two components per mode and experiment, plus two set-points on velocities
                assert len(lines) == 2 * n_exp + (2 if is_u else 0), (stem, ax.get_title())
                assert len(ax.get_legend().get_texts()) == len(lines)
                # sampled signals are steps held over the period, not ramps between samples
                assert {ln.get_drawstyle() for ln in lines} == {"steps-post"}
                panel = ax.get_title().split(": ")[-1]
                assert panel.startswith("a) velocity" if is_u else "b) voltage")
                if xlim is not None:
                    assert ax.get_xlim() == pytest.approx(xlim)
            assert axes[-1].get_xlabel() == "time from step (ms)"
        finally:
            plt.close(fig)


def test_the_paper_controller_figures_say_how_slow_its_cross_coupled_component_is(plan):
    _, panels, title, xlim = next(p for p in plan if p[0] == "reversal")
    fig = figures.draw_side_by_side(panels, title=title, xlim_ms=xlim)
    try:
        suptitle = fig.get_suptitle()
        assert "paper's PI: no finger: settling 12.51 ms (5 % band, bd; bq 4.51 ms)" in suptitle
        assert "psychoclick's controller: finger 0.7 N: settling 2.01 ms (5 % band, bq)" in suptitle
        # one velocity scale across the two controllers: they compare at a glance
        velocity = [ax for ax in fig.get_axes() if ax.get_ylabel() == "velocity (m/s)"]
        assert len({ax.get_ylim() for ax in velocity}) == 1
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
    for stem, panels, title, xlim in plan:
        fig = figures.draw_side_by_side(panels, title=title, xlim_ms=xlim)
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
    _, panels, title, xlim = next(p for p in plan if p[0] == "reversal")
    fig = figures.draw_side_by_side(panels, title=title, xlim_ms=xlim)
    try:
        for ax in fig.get_axes():
            texts = [t.get_text() for t in ax.get_legend().get_texts()]
            assert sum("no finger" in t for t in texts) == 2
            assert sum("finger 0.7 N" in t for t in texts) == 2
        # V_Bq and V_Lq are in different panels: the bending and the longitudinal column
        # (axes: the velocity row of both controllers, then the voltage row)
        v_bend, v_long = fig.get_axes()[4], fig.get_axes()[5]
        assert v_bend.get_title() == "paper's PI: b) voltage, bending"
        assert v_long.get_title() == "paper's PI: b) voltage, longitudinal"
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
        figures.draw_experiments([by["off_resonance_paper"], by["reversal_psychoclick_finger"]],
                                 title="x", labels=["a", "b"])


def test_overlay_of_different_controllers_labels_each(experiments):
    by = {e.name: e for e in experiments}
    pair = [by["reversal_psychoclick_finger"], by["reversal_decoupling_only_finger"]]
    fig = figures.draw_experiments(pair, title="t", labels=["a", "b"])
    try:
        texts = [t.get_text() for t in fig.get_axes()[1].get_legend().get_texts()]
        assert any("[paper's PI (eqs. 14-15) + decoupling]" in t for t in texts)
        assert any("+ load compensation]" in t for t in texts)
    finally:
        plt.close(fig)


def test_dq_vectors_say_model_and_controller(experiments, tmp_path):
    exp = next(e for e in experiments if e.name == "off_resonance_paper")
    fig = figures.draw_dq_vectors(exp)
    try:
        assert len(fig.get_axes()) == 2
        assert "averaged (d,q) model" in fig.get_suptitle()
        assert "paper's PI" in fig.get_suptitle()
    finally:
        plt.close(fig)
    path = figures.plot_dq_vectors(exp, tmp_path / "dq.png")
    assert path.stat().st_size > 0


def test_control_command_writes_both_controllers(tmp_path, capsys):
    import json

    from psychoclick.cli.main import main

    assert main(["control", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "reversal.png" in names and "off_resonance.png" in names
    assert "reversal_psychoclick_finger.png" not in names
    experiments = run_all(PLATE, controllers=CONTROLLERS)[1]
    assert names == sorted([f"{stem}.png" for stem, *_ in figures.figure_plan(experiments)]
                           + ["dq_vectors.png", "metrics.json"])
    out = capsys.readouterr().out
    assert f"wrote {len(names) - 1} figures" in out
    assert "reversal/paper/finger" in out and "reversal/psychoclick/finger" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["reversal"]) == {"paper", "psychoclick", "decoupling_only"}
    assert set(metrics["off_resonance"]) == {"paper", "psychoclick"}
