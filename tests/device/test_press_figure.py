"""The press figure (psychoclick press's press.png): its structure, and the press command's
controller choice."""

import numpy as np
import pytest

from psychoclick.device.figures import ROWS, ZOOM_MS, press_figure
from psychoclick.device.press_model import PressProfile
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, C2, CONTROLLERS, DEFAULT_CONTROLLER, TrialSpec

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)


@pytest.fixture(scope="module", params=[C1, C2], ids=["C1", "C2"])
def result(request):
    dev = SimulatedDevice()
    dev.reset(seed=0)
    return dev.run_trial(TrialSpec(condition=request.param), PRESS, seed=2)


def test_press_figure_structure(result):
    """Five rows x (whole press, zoom on f1, zoom on f2); every sampled trace a step plot;
    one legend per row, outside the axes, naming every trace; the zooms span 14 ms around
    their event; the tangential row shows the released shear (C2's whole stimulus)."""
    import matplotlib.pyplot as plt

    fig = press_figure(result)
    try:
        axes = np.array(fig.axes).reshape(len(ROWS), 3)
        n = result.t_s.size
        for row in axes:
            for ax in row:
                traces = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == n]
                assert traces and all(ln.get_drawstyle() == "steps-post" for ln in traces)
            legend = row[2].get_legend()
            assert legend is not None and all(a.get_legend() is None for a in row[:2])
            labels = [t.get_text() for t in legend.get_texts()]
            traces = [ln.get_label() for ln in row[2].get_lines() if len(ln.get_xdata()) == n]
            assert set(traces) <= set(labels)
            # outside: the legend starts right of the axes
            fig.canvas.draw()
            assert (legend.get_window_extent().x0
                    >= row[2].get_window_extent().x1 - 1e-6)
        counts = [len([ln for ln in axes[r, 0].get_lines() if len(ln.get_xdata()) == n])
                  for r in range(len(ROWS))]
        assert counts == [2, 8, 4, 3, 1]
        tangential = [t.get_text() for t in axes[ROWS.index("tangential"), 2].get_legend().get_texts()]
        assert any("released shear" in t for t in tangential)
        for col, t_ev in ((1, result.events.t_f1_s), (2, result.events.t_f2_s)):
            lo, hi = axes[0, col].get_xlim()
            assert (lo, hi) == pytest.approx((t_ev * 1e3 + ZOOM_MS[0], t_ev * 1e3 + ZOOM_MS[1]))
        # the released shear drawn is c_s F_N (1 - mu/mu0)
        rel = [ln for ln in axes[ROWS.index("tangential"), 0].get_lines()
               if ln.get_label().startswith("released")][0]
        from psychoclick.device.tactile import TactileModel, tactile_traces

        m = TactileModel()
        # in float64 from the float32 traces (the record's friction is rounded to float32)
        mu, _, _ = tactile_traces(result.u_m_s, result.force_true_n,
                                  result.spec.drive_frequency_hz, m)
        expected = m.shear_coefficient * np.maximum(result.force_true_n.astype(float), 0) * (
            1 - mu / m.mu0) * 1e3
        np.testing.assert_allclose(rel.get_ydata(), expected, rtol=1e-9, atol=1e-12)
    finally:
        plt.close(fig)


def test_press_names_its_controller(tmp_path, capsys):
    from psychoclick.cli import press
    from psychoclick.cli.main import main

    assert tuple(press.CONTROLLER_HELP) == tuple(CONTROLLERS)
    assert DEFAULT_CONTROLLER == "paper" and TrialSpec().controller == CONTROLLERS["paper"]
    assert not CONTROLLERS["paper"].decoupling and not CONTROLLERS["paper"].load_compensation
    try:
        assert main(["press", "--help"]) == 0
    except SystemExit as exc:
        assert exc.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--controller {paper,psychoclick}" in text and "(default: paper" in text
    assert main(["press", "--condition", "C1", "--controller", "psychoclick", "--seed", "4",
                 "--out", str(tmp_path)]) == 0
    assert "psychoclick controller" in capsys.readouterr().out
