"""Figures show the peaks they state: every plotted time series reaches its trajectory's refined maximum (the
summary's peak) within 0.1 %, on the paper's crane and a drawn one, for every figure that plots a start."""

import pytest
from cranes import problem_file

from softstart.comparison import compare
from softstart.plots import OVERLAYS, TIME_HISTORIES, overlay_figures
from softstart.problem import load


def _check_line(line, tr, name, scale):
    y = line.get_ydata()
    peak = tr.peak(name)[1] * scale
    assert max(y) == pytest.approx(peak, rel=1e-3), (line.get_label(), max(y), peak)


@pytest.mark.parametrize("crane", [None, 3])
def test_every_plotted_series_reaches_the_summarys_peak(crane, paper, tmp_path):
    p = paper if crane is None else load(problem_file(crane, tmp_path))
    abrupt = p.simulate("abrupt")
    for fig, name in zip(abrupt.plot(), TIME_HISTORIES):  # Figs. 5, 6, 7, 10, 11, 12 first, in this order
        _check_line(fig.axes[0].get_lines()[0], abrupt.trajectory, name, TIME_HISTORIES[name][3])
    # the comparison of laws and the before/after overlays: one line a start, labelled "<start>: overload ..."
    # three laws and no caps: no search for the time to cap, which the figures do not show
    cmp = compare(p.with_overrides({"laws": {"abrupt": {}, "linear": {}, "ei": {}}, "start.caps": {}})) \
        if crane is None else None
    groups = []
    if cmp is not None:
        figs = cmp.figures()
        groups.append(({law.name: law.trajectory for law in cmp.laws}, figs, "laws_"))
    opt = p.optimise()
    trs = {"abrupt start": abrupt.trajectory, "optimal start": opt.trajectory}
    groups.append((trs, overlay_figures(trs, opt.T, {}, {}), "compare_"))
    for trs, figs, prefix in groups:
        for name in OVERLAYS:
            ax = figs[f"{prefix}{name}.png"].axes[0]
            assert ax.get_xlim()[0] < 0  # a peak in the first milliseconds is drawn clear of the axis line
            lines = [ln for ln in ax.get_lines() if ": overload" in ln.get_label()]
            assert len(lines) == len(trs)
            for line, tr in zip(lines, trs.values()):
                _check_line(line, tr, name, TIME_HISTORIES[name][3])
