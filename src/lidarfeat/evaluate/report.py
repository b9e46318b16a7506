"""The results of an evaluation as a JSON file, a table and plots.

Files are written atomically: to a temporary file in the same folder, then
renamed over the target, so a reader never sees half a report.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..writers import atomic_file, check_output_file, json_ready
from .repeatability import epsilon_key

__all__ = ["map_axes", "write_json", "write_text", "figure_format", "save_figure", "format_table",
           "format_revisit_table", "plot_repeatability", "plot_scan", "plot_report",
           "busiest_scan", "to_world", "concat_features",
           "feature_extent", "draw_features", "ellipse_magnification", "KIND_COLOURS",
           "HEADLINE_EPSILON"]

#: The epsilon (metres) the tables show.
HEADLINE_EPSILON = 0.3


def write_text(path, text: str) -> None:
    """Write `text` to `path` atomically (UTF-8)."""
    with atomic_file(path) as f:
        f.write(text.encode("utf-8"))


def write_json(path, result: dict) -> None:
    """Write `result` as indented JSON, atomically; NaN and infinity become ``null``.

    Examples
    --------
    >>> import os, tempfile, json
    >>> p = os.path.join(tempfile.mkdtemp(), "r.json")
    >>> write_json(p, {"a": float("nan"), "b": [1.5]})
    >>> json.load(open(p))
    {'a': None, 'b': [1.5]}
    """
    write_text(path, json.dumps(json_ready(result), indent=2, allow_nan=False) + "\n")


def figure_format(path) -> str:
    """The matplotlib format of a figure file, checked before any work is done.

    Raises
    ------
    ValueError
        If the path cannot be written (:func:`lidarfeat.writers.check_output_file`),
        or its extension is not an image format matplotlib writes.

    Examples
    --------
    >>> figure_format("map.PNG")
    'png'
    >>> figure_format("map.xyz")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: map.xyz: unknown figure format '.xyz'; use one of ...
    """
    from matplotlib.figure import Figure

    path = check_output_file(path)
    fmt = path.suffix.lower().lstrip(".")
    supported = Figure().canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(f"{path}: unknown figure format {path.suffix!r}; use one of "
                         f"{', '.join('.' + k for k in sorted(supported))}")
    return fmt


def save_figure(fig, path, dpi: int = 100) -> None:
    """Save a matplotlib figure atomically, in the format of `path`'s extension."""
    fmt = figure_format(path)
    with atomic_file(path) as f:
        fig.savefig(f, format=fmt, dpi=dpi, bbox_inches="tight")


def _cell(value, fmt: str) -> str:
    return "-" if value is None or value != value else format(value, fmt)


def format_table(result: dict, *, epsilon: float = HEADLINE_EPSILON,
                 markdown: bool = False, compact: bool = False) -> str:
    """One row per detector: features per scan, time, and each gap's figures at `epsilon`.

    Columns: ``feat/scan``; ``us/scan`` (mean detection time, ``-`` when not
    measured in this run); then per gap ``k``: ``rep k`` (repeatability),
    ``chance k``, ``lift k`` and ``rms k`` (re-detection RMS, metres). When
    the result has them (see :func:`~lidarfeat.evaluate.run.evaluate_features`),
    ``clustered`` (share of features with another of their scan within
    0.3 m) follows ``feat/scan``, and ``thin k`` (repeatability of the
    features thinned to one per 0.3 m) follows each ``rep k``.

    Parameters
    ----------
    result : dict
        From :func:`~lidarfeat.evaluate.run.evaluate_log` (or its JSON).
    epsilon : float, default 0.3
    markdown : bool, default False
        A Markdown table instead of aligned plain text.
    compact : bool, default False
        Only ``feat/scan``, ``us/scan``, ``rep k`` and ``lift k`` per gap, and
        ``rms`` of the first gap: with the built-in detectors and three gaps,
        under 100 characters wide (the full figures are in the JSON).

    Examples
    --------
    >>> r = {"detectors": {"x": {"features_per_scan": 6.1, "time_per_scan_us": 120.0,
    ...      "repeatability": {"1": {"0.3": 0.8}}, "chance": {"1": {"0.3": 0.3}},
    ...      "lift": {"1": {"0.3": 2.67}}, "redetection_rms_m": {"1": 0.07}}}}
    >>> print(format_table(r))
    detector  feat/scan  us/scan  rep 1  chance 1  lift 1  rms 1
    x               6.1      120  0.800     0.300    2.67  0.070
    >>> print(format_table(r, markdown=True))
    | detector | feat/scan | us/scan | rep 1 | chance 1 | lift 1 | rms 1 |
    |---|---:|---:|---:|---:|---:|---:|
    | x | 6.1 | 120 | 0.800 | 0.300 | 2.67 | 0.070 |
    >>> print(format_table(r, compact=True))
    detector  feat/scan  us/scan  rep 1  lift 1  rms 1
    x               6.1      120  0.800    2.67  0.070
    """
    key = epsilon_key(epsilon)
    dets = result["detectors"]
    gaps = list(next(iter(dets.values()))["repeatability"]) if dets else []
    if compact:
        head = ["detector", "feat/scan", "us/scan"]
        head += [c for k in gaps for c in (f"rep {k}", f"lift {k}")]
        head += [f"rms {gaps[0]}"] if gaps else []
        rows = [[name, _cell(d["features_per_scan"], ".1f"), _cell(d["time_per_scan_us"], ".0f")]
                + [c for k in gaps for c in (_cell(d["repeatability"][k].get(key), ".3f"),
                                             _cell(d["lift"][k].get(key), ".2f"))]
                + ([_cell(d["redetection_rms_m"][gaps[0]], ".3f")] if gaps else [])
                for name, d in dets.items()]
        return _aligned([head] + rows)
    thinned = all("thinned" in d for d in dets.values())
    head = ["detector", "feat/scan"] + (["clustered"] if thinned else []) + ["us/scan"]
    for k in gaps:
        head += [f"rep {k}"] + ([f"thin {k}"] if thinned else []) + [
            f"chance {k}", f"lift {k}", f"rms {k}"]
    rows = []
    for name, d in dets.items():
        row = [name, _cell(d["features_per_scan"], ".1f")]
        row += [_cell(d["clustered"], ".2f")] if thinned else []
        row += [_cell(d["time_per_scan_us"], ".0f")]
        for k in gaps:
            row += [_cell(d["repeatability"][k].get(key), ".3f")]
            row += [_cell(d["thinned"]["repeatability"][k].get(key), ".3f")] if thinned else []
            row += [_cell(d["chance"][k].get(key), ".3f"),
                    _cell(d["lift"][k].get(key), ".2f"),
                    _cell(d["redetection_rms_m"][k], ".3f")]
        rows.append(row)
    return _markdown([head] + rows) if markdown else _aligned([head] + rows)


def format_revisit_table(result: dict, *, epsilon: float = HEADLINE_EPSILON,
                         markdown: bool = False, gap: int | None = None) -> str:
    """The revisit figures at `epsilon`: a line saying which pairs, then a row per detector.

    Columns per pose radius ``R`` (metres): ``rev R`` (repeatability over
    the revisit pairs), ``chance R`` and ``lift R`` (see
    :func:`~lidarfeat.evaluate.revisit.revisit`; the re-detection RMS is in
    the JSON). Empty when the result has
    no revisit figures (no reference poses); a single line when the log
    never comes back to a place.

    Parameters
    ----------
    result : dict
        From :func:`~lidarfeat.evaluate.run.evaluate_log` (or its JSON).
    epsilon : float, default 0.3
    markdown : bool, default False
        A Markdown table instead of aligned plain text.
    gap : int, optional
        Also ``feat/scan`` and the short-gap ``rep k`` of this gap, to
        compare with.

    Examples
    --------
    >>> r = {"protocol": {"revisit": {"radii_m": [1.5], "min_gap": 100, "max_partners": 50}},
    ...      "detectors": {"x": {"revisit": {"repeatability": {"1.5": {"0.3": 0.7}},
    ...          "chance": {"1.5": {"0.3": 0.25}}, "lift": {"1.5": {"0.3": 2.8}},
    ...          "pairs": {"1.5": 812}}}}}
    >>> print(format_revisit_table(r))
    revisit pairs (scans >= 100 apart, <= 50 per scan): 812 within 1.5 m
    detector  rev 1.5  chance 1.5  lift 1.5
    x           0.700       0.250      2.80
    """
    protocol = result.get("protocol", {}).get("revisit")
    dets = {n: d["revisit"] for n, d in result["detectors"].items() if "revisit" in d}
    if not protocol or not dets:
        return ""
    key = epsilon_key(epsilon)
    radii = [epsilon_key(r) for r in protocol["radii_m"]]
    pairs = next(iter(dets.values()))["pairs"]
    line = (f"revisit pairs (scans >= {protocol['min_gap']} apart, "
            f"<= {protocol['max_partners']} per scan): "
            + ", ".join(f"{pairs[r]} within {r} m" for r in radii))
    if not any(pairs[r] for r in radii):
        return line
    head = ["detector"] + (["feat/scan", f"rep {gap}"] if gap is not None else [])
    head += [c for r in radii for c in (f"rev {r}", f"chance {r}", f"lift {r}")]
    rows = []
    for name, d in dets.items():
        row = [name]
        if gap is not None:
            whole = result["detectors"][name]
            row += [_cell(whole["features_per_scan"], ".1f"),
                    _cell(whole["repeatability"][str(gap)].get(key), ".3f")]
        rows.append(row + [c for r in radii for c in (
            _cell(d["repeatability"][r].get(key), ".3f"), _cell(d["chance"][r].get(key), ".3f"),
            _cell(d["lift"][r].get(key), ".2f"))])
    if markdown:  # a blank line, or the table would continue the paragraph
        return line + "\n\n" + _markdown([head] + rows)
    return line + "\n" + _aligned([head] + rows)


def _markdown(rows) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |", "|---|" + "---:|" * (len(rows[0]) - 1)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows[1:]])


def _aligned(rows) -> str:
    width = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]

    def line(row):
        # Names flush left, numbers flush right.
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(row, width))).rstrip()

    return "\n".join(line(r) for r in rows)


def plot_repeatability(result: dict, axes) -> None:
    """Repeatability (solid) and chance (dotted) against epsilon, one axis per gap."""
    dets = result["detectors"]
    if not dets:
        return
    gaps = list(next(iter(dets.values()))["repeatability"])
    colours = _colours(list(dets))
    for ax, k in zip(np.atleast_1d(axes), gaps):
        for name, d in dets.items():
            eps = [float(e) for e in d["repeatability"][k]]
            rep = [np.nan if v is None else v for v in d["repeatability"][k].values()]
            luck = [np.nan if v is None else v for v in d["chance"][k].values()]
            ax.plot(eps, rep, "o-", color=colours[name], label=name, ms=4)
            ax.plot(eps, luck, ":", color=colours[name], lw=1.2)
        ax.set_title(f"scans k = {k} apart", fontsize=11)
        ax.set_xlabel("epsilon (m)", fontsize=10)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=9)
    np.atleast_1d(axes)[0].set_ylabel("repeatability (dotted: chance)", fontsize=10)


def plot_scan(scan, features: dict, ax, title: str = "") -> None:
    """One scan's returns (grey) with every detector's features, sensor frame.

    The legend goes outside the axes, to their right, so that it covers no data.
    """
    xy = scan.xy
    ax.plot(xy[:, 0], xy[:, 1], ".", color="0.45", ms=3, label=f"returns ({len(xy)})")
    colours = _colours(list(features))
    markers = "os^vDP*X"
    for i, (name, f) in enumerate(features.items()):
        p = np.asarray(f.xy if hasattr(f, "xy") else f).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], markers[i % len(markers)], mfc="none", mew=1.3, ms=8,
                color=colours[name], label=f"{name} ({len(p)})")
    ax.plot([0], [0], "k>", ms=8, label="sensor")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=11)
    ax.set_xlabel("x (m), forward", fontsize=10)
    ax.set_ylabel("y (m), left", fontsize=10)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=9)
    ax.legend(fontsize=9, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def busiest_scan(features: dict) -> int:
    """The scan with the most features over all detectors (the middle one of ties): one worth a map.

    Parameters
    ----------
    features : dict
        Detector name -> list of Features (or (N, 2) arrays), one per scan.

    Examples
    --------
    >>> import numpy as np
    >>> busiest_scan({"a": [np.zeros((1, 2)), np.zeros((3, 2)), np.zeros((3, 2))]})
    1
    """
    counts = np.sum([[len(f) for f in per_scan] for per_scan in features.values()], axis=0)
    best = np.flatnonzero(counts == counts.max())
    return int(best[np.argmin(np.abs(best - (len(counts) - 1) / 2))])


def plot_report(result: dict, scan, features: dict, path, title: str = "",
                dpi: int = 100) -> None:
    """Repeatability against epsilon per gap (top) and a map of `scan` (bottom), to `path`.

    Parameters
    ----------
    result : dict
        From :func:`~lidarfeat.evaluate.run.evaluate_log`.
    scan : Scan
        The scan to map.
    features : dict
        Detector name -> that scan's Features.
    path : str or Path
        Image file (format from the extension), written atomically.
    title : str
        Title of the map.
    dpi : int, default 100
        Resolution of raster formats.
    """
    # A bare Figure draws with Agg and leaves pyplot's global state alone.
    from matplotlib.figure import Figure

    gaps = max(1, len(result["protocol"]["gaps"]))
    fig = Figure(figsize=(max(9.0, 3.4 * gaps + 2.5), 9.5), layout="constrained")
    top_row, bottom_row = fig.subfigures(2, 1, height_ratios=(1, 1.5))
    top = np.atleast_1d(top_row.subplots(1, gaps, sharey=True))
    plot_repeatability(result, top)
    handles, labels = top[0].get_legend_handles_labels()
    top_row.legend(handles, labels, fontsize=9, loc="outside right upper")
    plot_scan(scan, features, bottom_row.subplots(), title)
    if result.get("log"):
        fig.suptitle(f"{result['log']} ({result['scans']} scans)", fontsize=12)
    save_figure(fig, path, dpi=dpi)


def _colours(names) -> dict:
    import matplotlib

    cycle = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    return {n: cycle[i % len(cycle)] for i, n in enumerate(names)}


#: Colour of each kind of feature in the figures.
KIND_COLOURS = {"corner": "#d62728", "circle": "#2ca02c"}


def map_axes(ax, lo, hi) -> None:
    """A map's axes: the box `lo` to `hi` (metres) at equal scale, labelled, on a light grid."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="#ececec", linewidth=0.6)
    ax.set_axisbelow(True)


def to_world(xy, pose) -> np.ndarray:
    """Points `xy` (N, 2) of the sensor frame in the frame where the sensor is at `pose`.

    Examples
    --------
    >>> to_world([[1.0, 0.0]], (2.0, 0.0, np.pi / 2)).round(6).tolist()
    [[2.0, 1.0]]
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.asarray(xy, dtype=np.float64).reshape(-1, 2) @ np.array([[c, s], [-s, c]]) \
        + np.asarray(pose[:2], dtype=np.float64)


def concat_features(features):
    """One :class:`~lidarfeat.Features` holding all of a sequence of them.

    Examples
    --------
    >>> from lidarfeat import Features
    >>> len(concat_features([Features.from_xy([[0.0, 1.0]]), Features.empty()]))
    1
    """
    from ..features import Features

    features = list(features)
    if not features:
        return Features.empty()
    return Features(*(np.concatenate([getattr(f, k) for f in features])
                      for k in ("xy", "scale", "strength", "cov", "kind")))


def feature_extent(features, margin: float = 0.3):
    """Lower-left and upper-right corners (metres) of the features' scale circles, plus `margin`.

    Examples
    --------
    >>> from lidarfeat import Features
    >>> lo, hi = feature_extent(Features.from_xy([[1.0, 2.0]], scale=[0.5]), margin=0.0)
    >>> lo.tolist(), hi.tolist()
    ([0.5, 1.5], [1.5, 2.5])
    """
    if not len(features):
        return np.full(2, np.inf), np.full(2, -np.inf)
    r = np.nan_to_num(features.scale, nan=0.0)[:, None] + margin
    return (features.xy - r).min(axis=0), (features.xy + r).max(axis=0)


def draw_features(ax, features, *, ellipse_sigma: float | None = None,
                  ellipse_scale: float = 1.0, alpha: float = 1.0, linewidth: float = 1.2,
                  zorder: float = 4) -> None:
    """Features on `ax`: a circle of each one's scale, its centre, and its covariance ellipse.

    Parameters
    ----------
    ax : matplotlib Axes
    features : Features
        In the frame of `ax` (metres).
    ellipse_sigma : float, optional
        Draw the ellipse of this many standard deviations (None: no ellipses).
    ellipse_scale : float, default 1
        Magnification of the ellipses, for covariances too small to see.
    alpha, linewidth, zorder
        Of the circles and centres.
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Ellipse

    if not len(features):
        return
    colours = [KIND_COLOURS.get(k, "black") for k in features.kind]
    circles = [Circle(xy, r) for xy, r in zip(features.xy, features.scale) if np.isfinite(r)]
    ax.add_collection(PatchCollection(
        circles, facecolors="none", edgecolors=[c for c, r in zip(colours, features.scale)
                                                if np.isfinite(r)],
        linewidths=linewidth, linestyles="--" if ellipse_sigma else "-", alpha=alpha,
        zorder=zorder))
    ax.scatter(features.xy[:, 0], features.xy[:, 1], s=12 * linewidth, c=colours, alpha=alpha,
               linewidths=0, zorder=zorder + 0.2)
    if ellipse_sigma is None:
        return
    ellipses, ellipse_colours = [], []
    for xy, cov, colour in zip(features.xy, features.cov, colours):
        if not np.all(np.isfinite(cov)):
            continue
        values, vectors = np.linalg.eigh(cov)
        half = ellipse_sigma * ellipse_scale * np.sqrt(np.clip(values, 0.0, None))
        angle = math.degrees(math.atan2(vectors[1, 1], vectors[0, 1]))
        ellipses.append(Ellipse(xy, 2 * half[1], 2 * half[0], angle=angle))
        ellipse_colours.append(colour)
    ax.add_collection(PatchCollection(ellipses, facecolors=ellipse_colours, alpha=0.35 * alpha,
                                      edgecolors=ellipse_colours, linewidths=0.8,
                                      zorder=zorder + 0.1))


def ellipse_magnification(features, sigma: float, target: float) -> float:
    """A round factor (1, 2, 5 x 10^k, at least 1) drawing the median ellipse about `target` wide.

    Parameters
    ----------
    features : Features
    sigma : float
        Standard deviations the ellipses show.
    target : float
        Wanted semi-major axis of the median ellipse, metres.

    Examples
    --------
    >>> from lidarfeat import Features
    >>> f = Features.from_xy([[0.0, 0.0]], cov=[[[1e-4, 0.0], [0.0, 1e-4]]])
    >>> ellipse_magnification(f, 3.0, 0.3)   # 3 sigma = 3 cm, wanted 30 cm
    10.0
    """
    cov = features.cov[np.all(np.isfinite(features.cov), axis=(1, 2))]
    if not len(cov):
        return 1.0
    major = sigma * np.sqrt(np.median(np.linalg.eigvalsh(cov)[:, 1]))
    if not major > 0 or major >= target:
        return 1.0
    wanted = target / major
    steps = [m * 10.0 ** e for e in range(0, 6) for m in (1.0, 2.0, 5.0)]
    return max(s for s in steps if s <= wanted)
