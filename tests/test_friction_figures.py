"""The friction figures: they build, draw what they are given (the series, the shaded
segments, the fitted lines with the fits' slopes) and are written as PNG and PDF."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from ipsdem.analysis.friction import a_minus_b, healing_rate, holds, segments, steady_friction
from ipsdem.analysis.friction import velocity_steps as step_states
from ipsdem.io.results import Results
from ipsdem.plotting.figures import save_figure
from ipsdem.plotting.friction_figures import (
    NAMES,
    friction_figures,
    plot_friction_series,
    plot_healing,
    plot_steady_friction,
    plot_velocity_profile,
    sliding_profile,
)

from test_friction_analysis import run_in_steps_hold_slide, slide_hold_slide, velocity_steps

VELOCITIES = [1e-6, 1e-5, 1e-4, 1e-3]


def steps_series(noise=0.0):
    t, mu, v = velocity_steps(VELOCITIES, a_b=0.004, noise=noise)
    thickness = 10.0 - 1e-3 * np.log(v / 1e-6)  # dilates with velocity
    porosity = 0.38 + 0.002 * np.log(v / 1e-6)
    return {"time": t, "friction": mu, "load_velocity": v, "thickness": thickness,
            "porosity": porosity}


def line(ax, prefix):
    found = [ln for ln in ax.get_lines() if str(ln.get_label()).startswith(prefix)]
    assert len(found) == 1, [ln.get_label() for ln in ax.get_lines()]
    return found[0]


def spans(ax):
    """The shaded segment spans of an axis (axvspan draws a Rectangle or a Polygon)."""
    return [p for p in ax.patches if p.get_zorder() == 0]


def test_series_figure_draws_each_series_and_shades_each_segment(tmp_path):
    ts = steps_series()
    fig = plot_friction_series(ts["time"], ts["friction"], velocity=ts["load_velocity"],
                               thickness=ts["thickness"], porosity=ts["porosity"])
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == ["friction [-]", "layer thickness [m]",
                                                "porosity [%]"]
    np.testing.assert_array_equal(axes[0].get_lines()[0].get_ydata(), ts["friction"])
    np.testing.assert_allclose(axes[2].get_lines()[0].get_ydata(), 100 * ts["porosity"])
    for ax in axes:
        assert len(spans(ax)) == len(VELOCITIES)
    labels = [t.get_text() for t in axes[0].texts]
    assert labels == [f"{v:.2g}" for v in VELOCITIES]
    paths = save_figure(fig, tmp_path, "series")
    assert [p.name for p in paths] == ["series.png", "series.pdf"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[1].stat().st_size > 0


def test_series_figure_shades_holds_and_takes_given_segments():
    t, mu, v = slide_hold_slide([300.0, 1000.0], beta=0.008)
    fig = plot_friction_series(t, mu, velocity=v)
    ax = fig.get_axes()[0]
    assert len(fig.get_axes()) == 1  # no thickness, no porosity
    segs = segments(v)
    assert len(spans(ax)) == len(segs)
    assert [x.get_text() for x in ax.texts] == ["1e-05", "hold", "1e-05", "hold", "1e-05"]
    # a segment too narrow for its label (the 10 s hold) is shaded but not labelled
    t2, mu2, v2 = slide_hold_slide([10.0, 3000.0], beta=0.008)
    ax2 = plot_friction_series(t2, mu2, velocity=v2).get_axes()[0]
    assert [x.get_text() for x in ax2.texts].count("hold") == 1 and len(spans(ax2)) == 5
    fig = plot_friction_series(t, mu, segs=segs[:2])
    assert len(spans(fig.get_axes()[0])) == 2
    fig = plot_friction_series(t, mu)  # no velocity: no shading
    assert spans(fig.get_axes()[0]) == []
    with pytest.raises(ValueError, match="friction must have one value per sample"):
        plot_friction_series(t, mu[:-1])


def test_steady_figure_line_has_the_fitted_slope_through_the_points():
    """Noise-free steps: the steady states lie on mu0 + (a - b) ln(v / v0), so the drawn
    line has slope a - b in ln v and passes through every point."""
    ts = steps_series()
    steady = steady_friction(ts["friction"], ts["load_velocity"])
    fit = a_minus_b(steady)
    fig = plot_steady_friction(steady)
    ax = fig.get_axes()[0]
    assert ax.get_xscale() == "log"
    fitted = line(ax, "a - b = ")
    x, y = np.log(fitted.get_xdata()), fitted.get_ydata()
    assert np.polyfit(x, y, 1)[0] == pytest.approx(fit.value, rel=1e-9)
    np.testing.assert_allclose(np.interp(np.log(VELOCITIES), x, y),
                               [s.friction for s in steady], atol=1e-9)
    assert "0.004" in fitted.get_label()


def test_steady_figure_band_is_the_slope_error_and_pivots_on_the_weighted_centroid():
    ts = steps_series(noise=0.002)
    steady = steady_friction(ts["friction"], ts["load_velocity"])
    fit = a_minus_b(steady)
    ax = plot_steady_friction(steady, fit).get_axes()[0]
    fitted = line(ax, "a - b = ")
    band = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(band) == 1
    verts = band[0].get_paths()[0].vertices
    x = np.log(fitted.get_xdata())
    w = 1 / np.array([s.stderr for s in steady]) ** 2  # the fit's weights
    xm = np.sum(w * np.log(VELOCITIES)) / w.sum()
    ym = np.sum(w * [s.friction for s in steady]) / w.sum()
    assert np.interp(xm, x, fitted.get_ydata()) == pytest.approx(ym, abs=1e-12)
    # at each end the band spans the slope's +- stderr over the distance from the centroid
    for v_end in (min(VELOCITIES), max(VELOCITIES)):
        ys = verts[np.isclose(verts[:, 0], v_end, rtol=1e-9), 1]
        assert np.ptp(ys) == pytest.approx(2 * fit.stderr * abs(math.log(v_end) - xm),
                                           rel=1e-6)


def test_healing_figure_line_has_beta_per_decade():
    hold_times = [10.0, 100.0, 1000.0, 10000.0]
    t, mu, v = slide_hold_slide(hold_times, beta=0.008)
    heals = holds(t, mu, v)
    fig = plot_healing(heals)
    ax = fig.get_axes()[0]
    pts = [ln for ln in ax.get_lines() if ln.get_label() == "holds"][0]
    np.testing.assert_allclose(pts.get_xdata(), hold_times)
    fitted = line(ax, "beta = ")
    slope = np.polyfit(np.log10(fitted.get_xdata()), fitted.get_ydata(), 1)[0]
    assert slope == pytest.approx(healing_rate(heals).value, rel=1e-9)
    assert slope == pytest.approx(0.008, abs=1e-6)


def test_empty_inputs_give_a_figure_with_a_message():
    for fig in (plot_steady_friction([]), plot_healing([])):
        texts = [t.get_text() for t in fig.get_axes()[0].texts]
        assert len(texts) == 1 and texts[0].startswith("no ")
    # one velocity: points, no fit
    ts = steps_series()
    one = steady_friction(ts["friction"][:2000], ts["load_velocity"][:2000])
    ax = plot_steady_friction(one).get_axes()[0]
    assert not [ln for ln in ax.get_lines() if str(ln.get_label()).startswith("a - b")]


def test_friction_figures_from_a_results_object_and_from_partial_series(tmp_path):
    t, mu, v = slide_hold_slide([10.0, 100.0, 1000.0], beta=0.008)
    res = Results(path=Path("run.h5"), config="", version="", status="finished",
                  phase_names=["shear"],
                  timeseries={"time": t, "friction": mu, "load_velocity": v,
                              "porosity": np.full(t.size, 0.4)})
    paths = friction_figures(res, tmp_path / "all")
    assert sorted(p.name for p in paths) == sorted(f"{n}.{e}" for n in NAMES
                                                   for e in ("png", "pdf"))
    assert all(p.stat().st_size > 0 for p in paths)
    # without velocity: the series figure and two figures that say what is missing
    paths = friction_figures({"time": t, "friction": mu}, tmp_path / "partial")
    assert len(paths) == 2 * len(NAMES)
    # without friction nothing can be drawn
    assert friction_figures({"time": t}, tmp_path / "none") == []
    assert not (tmp_path / "none").exists()


def test_steady_figure_fits_the_velocity_steps_and_shows_the_other_slides_open(
        tmp_path, monkeypatch):
    mu, v, _ = run_in_steps_hold_slide()
    steady, steps = steady_friction(mu, v), step_states(mu, v)
    ax = plot_steady_friction(steady, steps=steps).get_axes()[0]
    fitted = line(ax, "a - b = ")
    assert np.polyfit(np.log(fitted.get_xdata()), fitted.get_ydata(), 1)[0] == \
        pytest.approx(0.004, rel=1e-9)
    assert "n = 2" in fitted.get_label()
    marks = {c.get_label(): c.lines[0] for c in ax.containers}  # errorbar: label, markers
    assert marks["velocity steps (fitted)"].get_mfc() == "k"
    assert marks["run-in and slides after holds"].get_mfc() == "none"
    assert len(marks["run-in and slides after holds"].get_xdata()) == 2
    # short segments have no batch error (NaN): the steps are still told from the others
    mu6, v6, _ = run_in_steps_hold_slide(n=6)
    assert all(math.isnan(s.stderr) for s in steady_friction(mu6, v6))
    ax = plot_steady_friction(steady_friction(mu6, v6),
                              steps=step_states(mu6, v6)).get_axes()[0]
    marks = {c.get_label(): c.lines[0] for c in ax.containers}
    assert len(marks["velocity steps (fitted)"].get_xdata()) == 2
    assert len(marks["run-in and slides after holds"].get_xdata()) == 2
    # friction_figures draws the steps' fit
    seen = {}
    import ipsdem.plotting.friction_figures as ff
    real = ff.plot_steady_friction
    monkeypatch.setattr(ff, "plot_steady_friction",
                        lambda st, **kw: seen.update(kw) or real(st, **kw))
    friction_figures({"time": np.arange(mu.size, dtype=float), "friction": mu,
                      "load_velocity": v}, tmp_path)
    assert seen["steps"] == steps


def test_velocity_profile_figure_of_the_last_snapshot_while_the_plate_slides(tmp_path):
    """A band of 6 m rising linearly from 3 m in a 12 m layer: the figure draws the
    normalised profile and shades 0.1-0.9 of the band; a held plate's snapshot is passed
    over for the last sliding one."""
    from test_shear_profile import H, V_PLATE, band_profile, layer

    from ipsdem.io.results import Box, Snapshot

    x, v, r = layer(band_profile(3.0, 6.0), spread=0.0)
    plate = np.where(x[:, 2] > H - 0.5, 2, np.where(x[:, 2] < 0.5, 1, 0)).astype(np.int8)
    box = Box("periodic", bottom=0.0, top=H, lx=10.0, ly=10.0)
    sliding = Snapshot(position=x, velocity=v, radius=r, plate=plate, box=box)
    held = Snapshot(position=x, velocity=np.zeros_like(v), radius=r, plate=plate, box=box)
    res = Results(path=Path("run.h5"), config="", version="", status="finished",
                  phase_names=["shear"], timeseries={}, snapshots=[sliding, held])
    profile, band = sliding_profile(res)
    assert np.nanmax(profile.normalised) == pytest.approx(1.0, rel=1e-12)
    assert band.width == pytest.approx(6.0, rel=1e-9)
    ax = plot_velocity_profile(profile, band).get_axes()[0]
    (drawn,) = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
    np.testing.assert_allclose(drawn.get_xdata(), profile.normalised)
    np.testing.assert_allclose(drawn.get_ydata(), profile.z)
    assert any("width 6 m" in str(t.get_text()) for t in ax.get_legend().get_texts())
    assert sliding_profile(Results(path=Path("run.h5"), config="", version="",
                                   status="finished", phase_names=[], timeseries={},
                                   snapshots=[held])) is None
    res.timeseries.update(time=np.arange(10.0), friction=np.full(10, 0.4))
    names = {p.name for p in friction_figures(res, tmp_path)}
    assert "velocity_profile.png" in names
