"""What the benchmark plots share: the Pareto front against the Phong reference, log-axis tick
labels that do not crowd, and checks that no two texts of a figure overlap or run off it."""
import math


def pareto_front(points, reference=None):
    """Indices of the (time, error) points worth drawing a front through, fastest first: not
    dominated by another point (none is both faster and at most as wrong) and, when reference
    = (time, error) is given (Phong: its own error is 0), not beaten by it in both (a point at
    least as slow as the reference and at least as wrong is no trade-off at all). Points with
    a missing error are skipped."""
    idx = sorted((i for i, (t, e) in enumerate(points) if e is not None), key=lambda i: points[i])
    if reference is not None:
        ref_t, ref_e = reference
        idx = [i for i in idx if not (points[i][0] >= ref_t and points[i][1] >= ref_e)]
    front, best = [], math.inf
    for i in idx:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def tidy_log_axes(ax):
    """Tick labels of a log axis that do not crowd: over more than two decades only the powers of
    ten are labelled; within two, also 2 and 5 times them (matplotlib's default labels 2, 3,
    4 and 6 too, and they collide); plain numbers up to three decades."""
    import math as _math

    from matplotlib.ticker import FuncFormatter, NullFormatter

    def plain(value):
        # "%g" turns 1000000 into 1e+06 beside a plain 100000: whole numbers from 1,000 up are
        # written out with separators instead.
        return f"{value:,.0f}" if value >= 1000 and value == round(value) else f"{value:g}"

    def two_and_five(value, _):
        mantissa = value / 10 ** _math.floor(_math.log10(value)) if value > 0 else 0
        return plain(value) if round(mantissa, 6) in (2.0, 5.0) else ""

    for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        if axis.get_scale() != "log" or min(limits) <= 0:
            continue
        decades = _math.log10(max(limits) / min(limits))
        axis.set_minor_formatter(NullFormatter() if decades > 2.0 else FuncFormatter(two_and_five))
        if decades <= 3.0:  # few labels: plain numbers (0.5, 1, 2) read faster than 10^0
            axis.set_major_formatter(FuncFormatter(lambda value, _: plain(value)))


def _texts(fig):
    """The texts a reader sees: titles, axis labels, the tick labels of ticks in view (major
    and minor), annotations and legends of every axes, and the figure's own texts and
    legends; each artist once."""
    texts = list(fig.texts)
    for legend in fig.legends:
        texts += legend.get_texts()
    for ax in fig.axes:
        texts += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label]
        texts += ax.texts
        for axis in (ax.xaxis, ax.yaxis):
            # _update_ticks: the ticks inside the view limits, the ones matplotlib draws.
            texts += [tick.label1 for tick in axis._update_ticks() if tick.label1.get_visible()]
        if ax.get_legend() is not None:
            texts += ax.get_legend().get_texts()
    return list({id(t): t for t in texts}.values())


def texts_outside(fig):
    """[text] of the visible, non-empty texts of a figure that reach beyond its edges (cut off
    in the saved image); [] for a figure whose texts all fit."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.canvas.get_width_height()
    out = []
    for text in _texts(fig):
        if not text.get_visible() or not text.get_text().strip():
            continue
        box = text.get_window_extent(renderer)
        if box.x0 < -0.5 or box.y0 < -0.5 or box.x1 > width + 0.5 or box.y1 > height + 0.5:
            out.append(text.get_text())
    return out


def text_overlaps(fig):
    """[(text a, text b)] of the visible, non-empty texts of a drawn figure (titles, labels,
    tick labels, legends, annotations) whose boxes intersect; [] for a readable figure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = []
    for text in _texts(fig):
        if not text.get_visible() or not text.get_text().strip():
            continue
        box = text.get_window_extent(renderer)
        if box.width > 0 and box.height > 0:
            boxes.append((text.get_text(), box))
    clashes = []
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            # A shared edge is not an overlap: shrink each box by half a pixel.
            if (box_a.x0 + 0.5 < box_b.x1 - 0.5 and box_b.x0 + 0.5 < box_a.x1 - 0.5
                    and box_a.y0 + 0.5 < box_b.y1 - 0.5 and box_b.y0 + 0.5 < box_a.y1 - 0.5):
                clashes.append((a, b))
    return clashes
