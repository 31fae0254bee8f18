"""Quality rules of the book's figure functions (deltalib.book.figures).

Every figure function is built once on small inputs; the tests then read the figures'
layouts: maps over decades get a log colour scale labelled in the values' units, slider
steps and menu buttons keep the title and the axes, 3-D scenes are framed to their
content with a camera, menus sit clear of the title, legends sit outside the plot area,
and every figure is a light card (readable in the book's dark mode).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from deltalib import Geometry, casestudy, interval
from deltalib.book import figures

G = Geometry(a=30, b=70, R=20, r=10)
G_STAR = Geometry(**dict(zip(("a", "b", "R", "r"), casestudy.SELECTED)))
FOOL = Geometry(a=19.1, b=86.3, R=14.5, r=7.3)


def _plane(n=21, lo=1e-3, hi=10.0):
    x = np.linspace(-10, 10, n)
    y = np.linspace(-8, 8, n - 4)
    X, Y = np.meshgrid(x, y, indexing="ij")
    r = np.hypot(X, Y) / np.hypot(10, 8)
    values = lo * (hi / lo) ** r        # spans hi / lo, smallest at the centre
    values[0, 0] = np.nan               # a point outside W
    return x, y, values


@pytest.fixture(scope="module")
def all_figures():
    """One figure of every figure function, by name."""
    x, y, values = _plane()
    paving = interval.certify_box(FOOL, (40, 40, 30), tol=4.0)
    cert = interval.certify_accuracy(G_STAR, (8.0, 8.0, 6.0), G_STAR.home + [0, 4.0, 0],
                                     eps_rad=1e-3, rtol=0.2, max_boxes=30)
    eps = np.linspace(0.0, 0.2, 5)
    members = [SimpleNamespace(geometry=G, eta_W=0.5 + k / 10, kappa_W=1e-3 * (k + 1),
                               level2=(None if k == 2 else SimpleNamespace(eps_d_deg=0.1 + k / 100)))
               for k in range(3)]
    curves = [np.outer(eps, [1.0, 1.2, 0.8]) * (k + 1) for k in range(3)]
    pts = G.home + np.array([[0, 0, 0], [5, 0, 0], [0, 5, 3]])
    return {
        "pareto_front": figures.pareto_front([0.5, 0.6, 0.7], [1e-3, 2e-3, 4e-3], selected=1,
                                             thesis=[(0.4, 0.1), (0.5, 0.2)]),
        "workspace_and_box": figures.workspace_and_box(G, casestudy.BOX, n=15),
        "grid_convergence": figures.grid_convergence([10, 100, 1000], [1, 2, 3], [3, 2, 1], chosen=100),
        "level2_curves": figures.level2_curves(eps, np.outer(eps, [1, 1, 1]), [0.1, 0.1, 0.1],
                                               eps_d_deg=0.1, roots_deg=[0.1, None, 0.1]),
        "worst_error_locations": figures.worst_error_locations(pts, [0.1, 0.2, 0.3], (20, 20, 10),
                                                               G.home),
        "design_members_figure": figures.design_members_figure(members, eps, curves, [0.1, 0.1, 0.1]),
        "robot_figure": figures.robot_figure(G, G.home),
        "robot_path_slider": figures.robot_path_slider(G, pts, labels=["a", "b", "c"]),
        "workspace_presets": figures.workspace_presets([G, Geometry(a=40, b=80, R=10, r=10)],
                                                       ["one", "two"], box=casestudy.BOX, n=11),
        "workspace_slice": figures.workspace_slice(G, G.home[2], n=31),
        "plane_map": figures.plane_map(x, y, values, title="map", colorbar_title="kappa (cm^2)"),
        "plane_map_slider": figures.plane_map_slider([(x, y, values), (x, y, 2 * values)],
                                                     ["1", "2"], title="maps",
                                                     colorbar_title="kappa (cm^2)",
                                                     slider_prefix="z = "),
        "stiffness_ellipsoid_figure": figures.stiffness_ellipsoid_figure(G, G.home, n=12),
        "input_output_region": figures.input_output_region(G, G.home, 1e-3, n=3),
        "mesh_study_figure": figures.mesh_study_figure([10, 20], [1.0, 0.9]),
        "workspace_section": figures.workspace_section(G, boxes=[("box", (40, 40, 38), G.home)],
                                                       points=[("p", G.home)], n=31),
        "paving_slices": figures.paving_slices(paving, [paving.lo[2], paving.lo[2] + 2.0]),
        "paving_3d": figures.paving_3d(paving),
        "certified_leaves": figures.certified_leaves(cert, targets=[0.1, 0.1, 0.1]),
        "cost_bars": figures.cost_bars(["a", "b"], [0.01, 20.0], ["1 box", "2 boxes"]),
        "tolerance_budget": figures.tolerance_budget({"length": (0.6, 0.5, 0.5), "height": (0.4, 0.5, 0.5)},
                                                     tolerances={"length": "0.1 mm"}),
        "parallelogram_study": figures.parallelogram_study([0.0, 0.5, 1.0], {"s = 5": [1.0, 2.0, 3.0],
                                                                             "s = 10": [1.0, 1.5, 2.0]},
                                                           {"s = 5": [0.0, 0.2, 0.4], "s = 10": [0.0, 0.1, 0.2]},
                                                           threshold=1.1),
    }


def test_every_figure_function_is_covered(all_figures):
    skip = {"figure_bundle", "show", "glue_figure", "robot_points", "robot_traces"}
    assert set(figures.__all__) - skip == set(all_figures)


# --- log colour scales ---------------------------------------------------------------------

def test_plane_map_over_decades_has_a_log_scale_labelled_in_units():
    x, y, values = _plane(lo=1e-3, hi=10.0)            # four decades
    tr = figures.plane_map(x, y, values, title="t", colorbar_title="kappa (cm^2)").data[0]
    # the colours follow log10 of the values, the hover and the tick labels the values
    finite = np.isfinite(values.T)
    assert np.allclose(np.asarray(tr.z, float)[finite], np.log10(values.T[finite]), atol=1e-6)
    assert np.allclose(np.asarray(tr.customdata, float)[finite], values.T[finite], rtol=1e-6)
    assert tr.zmin == pytest.approx(math.log10(np.nanmin(values)), abs=1e-9)
    assert tr.zmax == pytest.approx(math.log10(np.nanmax(values)), abs=1e-9)
    ticks = [float(t) for t in tr.colorbar.ticktext]
    assert np.allclose(np.log10(ticks), tr.colorbar.tickvals)     # label = 10 ** position
    assert min(ticks) <= 1e-2 and max(ticks) >= 1.0 and len(ticks) >= 4
    assert tr.colorbar.title.text == "kappa (cm^2)"
    assert "customdata" in tr.hovertemplate


def test_plane_map_over_less_than_the_span_stays_linear():
    x, y, values = _plane(lo=1.0, hi=50.0)
    tr = figures.plane_map(x, y, values, title="t", colorbar_title="eta").data[0]
    assert tr.customdata is None and tr.colorbar.tickvals is None
    assert np.allclose(np.asarray(tr.z, float)[np.isfinite(values.T)],
                       values.T[np.isfinite(values.T)], rtol=1e-6)
    # values through zero (a signed map, or log10 values given by a chapter) stay linear
    tr = figures.plane_map(x, y, np.log10(values * 1e-4), title="t", colorbar_title="log").data[0]
    assert tr.customdata is None
    # and the choice can be forced either way
    x, y, wide = _plane()
    assert figures.plane_map(x, y, wide, title="t", colorbar_title="c", log=False).data[0].customdata is None
    assert figures.plane_map(x, y, values, title="t", colorbar_title="c", log=True).data[0].customdata is not None


def test_plane_map_slider_shares_one_log_range():
    x, y, values = _plane()
    fig = figures.plane_map_slider([(x, y, values), (x, y, 100 * values)], ["a", "b"], title="t",
                                   colorbar_title="e (cm)", slider_prefix="z = ")
    lo, hi = np.nanmin(values), np.nanmax(100 * values)
    for fr in fig.frames:
        tr = fr.data[0]
        assert tr.zmin == pytest.approx(math.log10(lo)) and tr.zmax == pytest.approx(math.log10(hi))
        assert tr.colorbar.ticktext is not None


# --- sliders and menus keep the title ---------------------------------------------------------

def _title_text(layout_like):
    t = layout_like.get("title")
    if isinstance(t, dict):
        return t.get("text")
    return t


def _check_layout_change(change, name):
    """A layout change of an update/relayout step: a title only as title.text or a dict
    with text (plotly.js >= 3 drops a bare string title), never an axis reset."""
    for key, value in change.items():
        if key == "title":
            assert isinstance(value, dict) and value.get("text"), (name, change)
        elif key.startswith("title"):
            assert key == "title.text" and value, (name, change)
        else:
            assert not key.startswith(("xaxis", "yaxis", "scene")), (name, key)


def _steps(fig):
    for s in fig.layout.sliders or ():
        for st in s.steps:
            yield st
    for m in fig.layout.updatemenus or ():
        for b in m.buttons:
            yield b


def test_every_step_and_button_keeps_the_title(all_figures):
    seen = 0
    for name, fig in all_figures.items():
        assert fig.layout.title.text, name
        frames = {f.name: f for f in fig.frames}
        for st in _steps(fig):
            seen += 1
            args = list(st.args)
            assert st.method in ("restyle", "update", "animate"), (name, st.method)
            if st.method == "update":
                assert len(args) >= 1
                if len(args) > 1:
                    _check_layout_change(args[1], name)
            elif st.method == "animate":
                for fname in args[0]:
                    lay = frames[fname].layout.to_plotly_json()
                    if "title" in lay:
                        assert lay["title"].get("text"), (name, fname)
                    assert not any(k.startswith(("xaxis", "yaxis", "scene")) for k in lay), name
    assert seen >= 12


def test_pareto_member_slider_carries_its_title():
    fig = figures.design_members_figure(
        [SimpleNamespace(geometry=G, eta_W=0.5, kappa_W=1e-3, level2=SimpleNamespace(eps_d_deg=0.1))] * 2,
        np.linspace(0, 0.2, 3), [np.zeros((3, 3))] * 2, [0.1, 0.1, 0.1])
    titles = [st.args[1]["title.text"] for st in fig.layout.sliders[0].steps]
    assert titles[0] == fig.layout.title.text and all("eps_d=0.1000 deg" in t for t in titles)
    assert all(t.startswith(f"Pareto member {k + 1}") for k, t in enumerate(titles))


def test_menus_sit_between_the_title_and_the_plot(all_figures):
    n = 0
    for name, fig in all_figures.items():
        for m in fig.layout.updatemenus or ():
            n += 1
            lay = fig.layout
            assert lay.title.yref == "container" and lay.title.yanchor == "top", name
            title_bottom = (1 - lay.title.y) * lay.height + 30      # px from the top
            assert m.yanchor == "bottom" and m.y >= 1.0, name         # above the plot area
            menu_top = lay.margin.t - 30                              # a menu is ~25 px high
            assert title_bottom <= menu_top, (name, title_bottom, menu_top)
    assert n >= 1


# --- 3-D scenes ---------------------------------------------------------------------------------

def _data_extent(fig, scene="scene"):
    pts = []
    for t in fig.data:
        if getattr(t, "scene", None) not in (None, scene) or t.type in ("isosurface",):
            continue
        if t.type in ("scatter3d", "mesh3d", "surface") and t.x is not None:
            flat = lambda a: [np.nan if v is None else v for v in np.ravel(np.asarray(a, object))]
            xs, ys, zs = flat(t.x), flat(t.y), flat(t.z)
            pts.append(np.stack([xs, ys, zs], -1).astype(float))
    if not pts:
        return None
    p = np.concatenate(pts)
    p = p[np.all(np.isfinite(p), 1)]
    return p.min(0), p.max(0)


def test_3d_scenes_have_aspect_camera_and_frame_their_data(all_figures):
    n = 0
    for name, fig in all_figures.items():
        present = fig.layout.to_plotly_json()
        for key in ("scene", "scene2"):
            has3d = any(t.type in ("scatter3d", "isosurface", "mesh3d", "surface")
                        and (getattr(t, "scene", None) or "scene") == key for t in fig.data)
            if not has3d:
                continue
            assert key in present, (name, key)
            sc = fig.layout[key]
            n += 1
            assert sc.aspectmode in ("manual", "data", "cube"), (name, key)
            assert sc.camera.eye.x is not None and sc.camera.up.z is not None, (name, key)
            rng = np.array([sc.xaxis.range, sc.yaxis.range, sc.zaxis.range], float)
            lo, hi = rng.min(1), rng.max(1)
            ext = _data_extent(fig, key)
            if ext is not None:                        # every drawn point inside the ranges
                assert np.all(ext[0] >= lo - 1e-9) and np.all(ext[1] <= hi + 1e-9), (name, key)
                if name not in ("robot_figure", "robot_path_slider") and not any(
                        t.type == "isosurface" for t in fig.data):
                    # framed to the content: the longest axis at most 1.5 times the data
                    span = np.maximum(ext[1] - ext[0], 1e-9)
                    assert (hi - lo).max() <= 1.5 * span.max(), (name, key)
            if sc.aspectmode == "manual":
                r = np.array([sc.aspectratio.x, sc.aspectratio.y, sc.aspectratio.z])
                want = np.maximum((hi - lo) / (hi - lo).max(), 0.3)
                if name not in ("robot_figure", "robot_path_slider"):
                    assert np.allclose(r, want, rtol=1e-6), (name, key, r, want)
    assert n >= 9


def test_workspace_scene_is_framed_to_the_workspace():
    fig = figures.workspace_and_box(G, casestudy.BOX, n=21)
    sc = fig.layout.scene
    reach = G.a + G.b
    z = sorted(sc.zaxis.range)
    # W spans z in (0, a + b]; the frame is W's extent plus a small pad, z down
    assert sc.zaxis.range[0] > sc.zaxis.range[1]
    assert -0.1 * reach <= z[0] <= 0.3 * reach and reach * 0.9 <= z[1] <= reach * 1.15


# --- legends and the card ------------------------------------------------------------------------

def test_legends_outside_the_plot_area_and_light_cards(all_figures):
    for name, fig in all_figures.items():
        lay = fig.layout
        assert lay.paper_bgcolor == "white", name
        shown = [t for t in fig.data if t.showlegend is not False and t.name]
        if len(shown) < 2 or lay.showlegend is False:
            continue
        lg = lay.legend
        outside = (lg.y is not None and (lg.y <= 0.0 and lg.yanchor == "top"
                                         or lg.y >= 1.0 and lg.yanchor == "bottom"))
        assert outside, (name, lg.x, lg.y, lg.yanchor)


def test_cost_bars_leave_room_for_their_labels():
    fig = figures.cost_bars(["a", "b"], [0.01, 20.0], ["x", "y"])
    lo, hi = fig.layout.yaxis.range
    assert lo < math.log10(0.01) and hi >= math.log10(20.0) + 0.5
    assert fig.data[0].cliponaxis is False
