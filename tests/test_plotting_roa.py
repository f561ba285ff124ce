"""Fig. 4 (``plotting.roa.roa_figure``) draws the summary's numbers where they belong: the certified,
exact and empirical DT intervals at θ = 0 and the CT tube per section in absolute θ̇ = θ̇* + y, a
two-colour map whose cells are exactly the runs' recovered flags, every legend outside its axes,
and labels that call only the proven interval certified.

The summaries are built directly (the fields the figure reads; the rest left ``None``) from
numbers of a quick study, so the test needs no computation; each check compares the drawn
artists with those input numbers."""

from __future__ import annotations

import dataclasses

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import QuadMesh  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from rimless_jax.analysis.study import CTSummary, DTSummary, OpenLoopSummary, StudySummary  # noqa: E402
from rimless_jax.experiments.io import save_figure  # noqa: E402
from rimless_jax.plotting.roa import MAP_COLOURS, StepsMap, absolute_intervals, roa_figure  # noqa: E402

DT_STAR = -1.0737401607741963
CT_THETA = [-0.314, -0.157, 0.0, 0.157, 0.314]
CT_STAR = [-2.316, -1.560, DT_STAR, -1.268, -1.949]
TUBE = [0.212, 0.296, 0.324, 0.237, 0.179]


def _module(cls, **given):
    """``cls`` with the given fields and every other field ``None`` (the figure must not read them)."""
    names = [f.name for f in dataclasses.fields(cls)]
    assert set(given) <= set(names), set(given) - set(names)
    return cls(**{n: given.get(n) for n in names})


def _summary(*, certified=(None, 1.5846), dt_sound=True, tube_sound=True, ct_certified=None) -> StudySummary:
    dt = _module(
        DTSummary, theta=[0.0], theta_dot_star=[DT_STAR], certified=[list(certified)], certified_excluded=[[-DT_STAR]],
        sound=[dt_sound], certified_fraction_of_true_upper=[0.99999999838], exact=[[-3.0, 1.5846]],
        exact_open_ends=[[True, False]], empirical=[[-3.0, 1.5844]], empirical_open_ends=[[True, False]],
        sos=[[-7.8615, 7.8161]], sos_taylor=[[-3.9371, 3.9371]], n_samples=29,
    )
    ct = _module(
        CTSummary, theta=CT_THETA, theta_dot_star=CT_STAR,
        empirical=[[-3.0, 1.10], [-3.0, 3.0], [-3.0, 1.76], [-3.0, 1.07], [-3.0, 0.86]],
        empirical_open_ends=[[True, False], [True, True], [True, False], [True, False], [True, False]],
        sos_tube=[[-t, t] for t in TUBE], sound_tube=tube_sound, n_violations_tube=0 if tube_sound else 3,
        sos=[[-1.19, 1.19], [-2.03, 2.03], [-2.93, 2.93], [-1.08, 1.08], [-0.93, 0.93]], n_samples=137,
        **({} if ct_certified is None else dict(
            certified=[[None, None], [None, None], list(ct_certified), [None, None], [None, None]],
            sound=[False, False, True, False, False],
            certified_fraction_of_empirical_upper=[None, None, ct_certified[1] / 1.76, None, None])),
    )
    ol = OpenLoopSummary(theta=CT_THETA, theta_dot_star=CT_STAR, empirical=[[-3.0, 0.37]] * 5,
                         empirical_open_ends=[[True, False]] * 5)
    return _module(StudySummary, n_steps=15, paper_epsilon_roa=1.038, dt=dt, ct=ct, open_loop=ol,
                   epsilon_roa=-4.887, epsilon_roa_empirical=0.177, epsilon_roa_certified=None)


def _map() -> StepsMap:
    th, thd = np.linspace(-0.3, 0.3, 7), np.linspace(-5.0, 2.5, 11)
    rec = (thd[None, :] < 0.5 - 3.0 * np.abs(th[:, None])) & (np.abs(thd[None, :]) > 1e-12)  # a wedge, θ̇ = 0 stalls
    steps = np.where(rec, 15, np.arange(rec.size).reshape(rec.shape) % 3)
    return StepsMap(theta=th, theta_dot=thd, steps=steps, recovered=rec, n_steps=15, conv_tol=0.05)


@pytest.fixture(scope="module")
def drawn():
    fig = roa_figure(_summary(), _map())
    fig.canvas.draw()
    yield fig
    plt.close(fig)


def _bar(fig, gid) -> Rectangle:
    (r,) = [a for a in fig.findobj(Rectangle) if a.get_gid() == gid]
    return r


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_absolute_intervals_shift_by_theta_dot_star_and_keep_open_ends():
    got = absolute_intervals([[None, 1.0], [-2.0, 0.5]], [-1.0, -2.0])
    np.testing.assert_array_equal(got, [[np.nan, 0.0], [-4.0, -1.5]])


@pytest.mark.parametrize("certified", [(-0.9, 1.5846), (None, 1.5846)])
def test_dt_certified_bar_is_the_certified_interval_in_absolute_theta_dot(certified):
    fig = roa_figure(_summary(certified=certified), _map())
    r = _bar(fig, "dt-certified")
    ax = r.axes
    assert r.get_y() + r.get_height() == pytest.approx(DT_STAR + certified[1], abs=1e-12)
    if certified[0] is None:  # unbounded below: to the axis edge, with an "unbounded" note
        assert r.get_y() == pytest.approx(ax.get_ylim()[0], abs=1e-12)
        assert any(t.get_text() == "unbounded" for t in ax.texts)
    else:
        assert r.get_y() == pytest.approx(DT_STAR + certified[0], abs=1e-12)
        assert not any(t.get_text() == "unbounded" for t in ax.texts)
    # the same interval on the map, at θ = 0 (its unbounded end at the grid's lower edge)
    (line,) = [a for a in fig.findobj() if a.get_gid() == "dt-map-certified"]
    np.testing.assert_allclose(line.get_xdata(), [0.0, 0.0])
    lo = -5.0 if certified[0] is None else DT_STAR + certified[0]
    np.testing.assert_allclose(line.get_ydata(), [lo, DT_STAR + certified[1]], atol=1e-12)
    plt.close(fig)


def test_dt_exact_and_empirical_bars_and_clipped_diagnostics(drawn):
    for gid, (lo, hi) in (("dt-exact", (-3.0, 1.5846)), ("dt-empirical", (-3.0, 1.5844))):
        r = _bar(drawn, gid)
        assert (r.get_y(), r.get_y() + r.get_height()) == pytest.approx((DT_STAR + lo, DT_STAR + hi), abs=1e-12)
    # the degree-2 fit's SOS (about ±7.8) runs off both ends: clipped, each end's value written at the edge
    r = _bar(drawn, "dt-sos")
    assert (r.get_y(), r.get_y() + r.get_height()) == pytest.approx(r.axes.get_ylim(), abs=1e-12)
    notes = {t.get_text() for t in r.axes.texts}
    assert {f"to {DT_STAR - 7.8615:.2f}", f"to {DT_STAR + 7.8161:.2f}"} <= notes


def test_ct_tube_is_drawn_per_section_in_absolute_theta_dot(drawn):
    (tube,) = [a for a in drawn.findobj() if a.get_gid() == "ct-sos-tube"]
    xy = np.concatenate([p.vertices for p in tube.get_paths()])
    for th, star, t in zip(CT_THETA, CT_STAR, TUBE):
        for y in (star - t, star + t):
            assert np.min(np.hypot(xy[:, 0] - th, xy[:, 1] - y)) < 1e-12, (th, y)


def test_map_has_exactly_two_classes_matching_recovered(drawn):
    dmap = _map()
    (mesh,) = [a for a in drawn.findobj(QuadMesh) if a.get_gid() == "dt-map"]
    cells = np.asarray(mesh.get_array()).reshape(len(dmap.theta_dot), len(dmap.theta))
    np.testing.assert_array_equal(cells, dmap.recovered.T.astype(int))
    assert set(np.unique(cells)) == {0, 1}
    cmap = mesh.get_cmap()
    assert cmap.N == 2
    # the mesh's own colours of a failed and a recovered cell are the two legend patches' colours
    rgba = mesh.to_rgba(np.array([0, 1]))
    np.testing.assert_allclose(rgba, [to_rgba(c) for c in MAP_COLOURS])
    leg = mesh.axes.get_legend()
    patches = {h.get_label().split(":")[0]: h.get_facecolor() for h in leg.legend_handles if isinstance(h, Patch)}
    assert set(patches) == {"recovered", "failed"}
    np.testing.assert_allclose(patches["failed"], to_rgba(MAP_COLOURS[0]))
    np.testing.assert_allclose(patches["recovered"], to_rgba(MAP_COLOURS[1]))
    assert "white" not in mesh.axes.get_title()
    n_failed = int((~dmap.recovered).sum())
    assert any(f"({n_failed} of {dmap.recovered.size} starts" in t for t in _legend_texts(drawn))


def test_every_legend_lies_outside_its_axes_and_inside_the_saved_canvas(drawn, tmp_path):
    r = drawn.canvas.get_renderer()
    legends = [ax for ax in drawn.axes if ax.get_legend() is not None]
    assert len(legends) == 3
    for ax in legends:
        box, frame = ax.get_legend().get_window_extent(r), ax.get_window_extent(r)
        assert not box.overlaps(frame), (ax.get_title(), box, frame)
        assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= drawn.bbox.x1 + 1 and box.y1 <= drawn.bbox.y1 + 1
    path = save_figure(roa_figure(_summary(), _map()), tmp_path / "roa.png", bbox_inches="tight")
    img = plt.imread(path)
    assert img.ndim == 3 and img.shape[0] > 500 and img.shape[1] > 1000


def test_only_the_proven_interval_is_called_certified(drawn):
    texts = _legend_texts(drawn)
    claims = [t for t in texts if "certif" in t.lower() and "not certified" not in t and "excluded" not in t]
    assert claims and all(t.startswith("certified: validated interval") or t.startswith("DT certified") for t in claims)
    assert "SOS tube, one level (sampled-sound, not certified)" in texts
    assert sum("unsound diagnostic (not certified)" in t for t in texts) == 3  # DT fit, DT Taylor, CT slices
    # a refuted certificate or tube says so, and nothing is called certified
    fig = roa_figure(_summary(dt_sound=False, tube_sound=False), _map())
    texts = _legend_texts(fig)
    assert not [t for t in texts if "certified" in t and "not certified" not in t and "excluded" not in t]
    assert any("UNSOUND against the exact ROA" in t for t in texts)
    assert any(t.startswith("SOS tube, one level: UNSOUND (3 sampled failures") for t in texts)
    plt.close(fig)


def test_ct_certified_interval_is_drawn_at_theta_zero_where_the_certificate_ran():
    fig = roa_figure(_summary(ct_certified=(-3.0, 1.0727)), _map())
    bars = [a for ax in fig.axes for a in ax.collections if a.get_gid() == "ct-certified"]
    assert len(bars) == 1
    (seg,) = bars[0].get_segments()
    assert np.allclose(seg[:, 0], 0.0) and np.allclose(sorted(seg[:, 1]), [DT_STAR - 3.0, DT_STAR + 1.0727])
    assert any("0.609 of the empirical" in ax.get_title() for ax in fig.axes)
    none = roa_figure(_summary(), _map())
    assert not [a for ax in none.axes for a in ax.collections if a.get_gid() == "ct-certified"]
    assert any("certificate not run" in ax.get_title() for ax in none.axes)


def test_full_model_slices_draw_the_proven_ellipsoid_section():
    """``plotting.full_roa``: the proven ellipsoid's section by each slice plane (a synthetic
    certificate and slices, no computation): every drawn point satisfies d_abᵀ S_ab d_ab = ρ for the
    plane's 2 × 2 block, the CT row without a certificate draws none, and the title says which."""
    from rimless_jax.analysis.full_roa import FullROASlice
    from rimless_jax.analysis.validated_full import ValidatedFull
    from rimless_jax.plotting.full_roa import full_roa_figure

    ys = np.array([0.318, -1.07, 0.012])
    S = np.array([[3.0, -0.5, 0.1], [-0.5, 1.6, -0.03], [0.1, -0.03, 1.0]])
    cert = ValidatedFull(y_star=ys.tolist(), shape=S.tolist(), rho=2.5e-3, contraction=0.96,
                         half_widths=[0.02, 0.034, 0.05], volume=1.5e-4, failure="", seconds=1.0)
    g = np.linspace(-1, 1, 4)

    def sl(c, axes, fixed):
        return FullROASlice(controller=c, axes=axes, fixed=fixed, x=g, y=g, recovered=np.ones((4, 4), bool),
                            status=np.zeros((4, 4), int), fixed_point=ys, n_steps=8, conv_tol=0.05)

    pair = lambda c: (sl(c, ("phi", "theta_dot"), ("phi_dot", ys[2])), sl(c, ("theta_dot", "phi_dot"), ("phi", ys[0])))
    fig = full_roa_figure({"dt": pair("dt"), "ct": pair("ct")}, certified={"dt": cert})
    lines = {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if (ln.get_gid() or "").startswith("certified")}
    assert set(lines) == {"certified-dt-phi-theta_dot", "certified-dt-theta_dot-phi_dot"}
    for gid, ij in (("certified-dt-phi-theta_dot", [0, 1]), ("certified-dt-theta_dot-phi_dot", [1, 2])):
        d = lines[gid].get_xydata() - ys[ij]
        np.testing.assert_allclose(np.einsum("ni,ij,nj->n", d, S[np.ix_(ij, ij)], d), cert.rho, rtol=1e-9)
    assert "proven ellipsoid: DT" in fig._suptitle.get_text()
    plt.close(fig)
