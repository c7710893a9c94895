"""`mcplan sweep-report DIR`: a feasibility map (PNG) and a table of every point (HTML).

A point's outcome is "feasible" when every stage is, else its first stage that is not, with the
reason it gives (e.g. "kinematic: LF: no collision-free region path"). The map has one panel per
pair of parameters; where several points share a pair's values (a grid of three or more
parameters), the cell shows their most common outcome and how many of them are feasible.
"""

from __future__ import annotations

import collections
import html
import itertools
import json
import textwrap
from pathlib import Path

from ..errors import SpecError
from .results import GUARD, read_results

MAP = "feasibility.png"
TABLE = "results.html"
FEASIBLE_COLOUR = "#2ca02c"
LEGEND_POINTS = 8
#: Colours of the failure outcomes, in order of first appearance (no green among them).
FAILURE_COLOURS = ("#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def outcome(row: dict, stages: list[str]) -> str:
    """"feasible", or the first stage that is not with its reason's first clause (up to a ";": the
    rest, such as where the narrowest point is, differs between points and stays in the table)."""
    for stage in stages:
        status = row[f"{stage}.status"]
        if status != "feasible":
            return f"{stage}: {(row[f'{stage}.reason'] or status).split(';')[0].strip()}"
    return "feasible"


def sweep_layout(out: Path) -> tuple[list[str], list[str], list[dict]]:
    """(stages, parameter columns, rows) of a results folder."""
    guard = Path(out) / GUARD
    if not guard.exists():
        raise SpecError(out, GUARD, "not a results folder of `mcplan sweep` (no sweep.json)")
    recorded = json.loads(guard.read_text())
    return recorded["stages"], recorded["parameters"], read_results(out).to_pylist()


def write_report(out: str | Path) -> tuple[Path, Path]:
    out = Path(out)
    stages, parameters, rows = sweep_layout(out)
    outcomes = [outcome(row, stages) for row in rows]
    colours = {"feasible": FEASIBLE_COLOUR}
    for name in outcomes:
        if name not in colours:
            colours[name] = FAILURE_COLOURS[(len(colours) - 1) % len(FAILURE_COLOURS)]
    map_path = write_map(out / MAP, parameters, rows, outcomes, colours)
    table_path = write_table(out / TABLE, stages, parameters, rows, outcomes, colours)
    return map_path, table_path


def axis(values: list) -> tuple[list[float], list[str] | None]:
    """Positions of a parameter's values on an axis, and tick labels when they are not numbers."""
    if all(isinstance(v, (int, float)) for v in values):
        return [float(v) for v in values], None
    labels = sorted({str(v) for v in values})
    return [float(labels.index(str(v))) for v in values], labels


def write_map(path: Path, parameters: list[str], rows: list[dict], outcomes: list[str], colours: dict) -> Path:
    import matplotlib.pyplot as plt

    figure = map_figure(parameters, rows, outcomes, colours)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def map_figure(parameters: list[str], rows: list[dict], outcomes: list[str], colours: dict):
    """The map: a panel per pair of parameters, and below them a legend of every outcome, each label
    wrapped to the figure's width (constrained layout makes room for it: nothing is clipped)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = list(itertools.combinations(parameters, 2)) or [(parameters[0], None)]
    columns = min(len(pairs), 3)
    lines = (len(pairs) + columns - 1) // columns
    figure, panels = plt.subplots(lines, columns, figsize=(5.2 * columns, 4.2 * lines + 1.0), squeeze=False,
                                  layout="constrained")
    for panel, (x_name, y_name) in zip(panels.flat, pairs):
        draw_pair(panel, x_name, y_name, rows, outcomes, colours)
    for panel in list(panels.flat)[len(pairs):]:
        panel.set_visible(False)
    width = int(5.2 * columns * 72 / (0.62 * LEGEND_POINTS)) - 8   # characters on a line (a glyph ≈ 0.62 em)
    handles = [plt.Line2D([], [], marker="s", linestyle="", markersize=10, color=c,
                          label=textwrap.fill(name, width, break_long_words=True)) for name, c in colours.items()]
    figure.legend(handles=handles, loc="outside lower center", ncol=1, fontsize=LEGEND_POINTS, frameon=False)
    return figure


def draw_pair(panel, x_name: str, y_name: str | None, rows: list[dict], outcomes: list[str], colours: dict) -> None:
    """One panel: a cell per distinct (x, y), coloured by the most common outcome there; rectangles
    filling the grid when the values form one, dots otherwise (random designs)."""
    from matplotlib.patches import Rectangle

    xs, x_labels = axis([row[x_name] for row in rows])
    ys, y_labels = axis([row[y_name] for row in rows]) if y_name else ([0.0] * len(rows), None)
    cells = collections.defaultdict(list)
    for x, y, name in zip(xs, ys, outcomes):
        cells[(x, y)].append(name)
    grid_x, grid_y = sorted(set(xs)), sorted(set(ys))
    grid = len(cells) == len(grid_x) * len(grid_y)
    width = min((b - a for a, b in zip(grid_x, grid_x[1:])), default=1.0)
    height = min((b - a for a, b in zip(grid_y, grid_y[1:])), default=1.0)
    for (x, y), names in cells.items():
        common = collections.Counter(names).most_common(1)[0][0]
        if grid:
            panel.add_patch(Rectangle((x - width / 2, y - height / 2), width, height, color=colours[common], ec="white"))
        else:
            panel.scatter([x], [y], s=40, color=colours[common], edgecolors="white")
        if len(names) > 1:
            panel.annotate(f"{names.count('feasible')}/{len(names)}", (x, y), ha="center", va="center", fontsize=7)
    if grid:
        panel.set_xlim(grid_x[0] - width / 2, grid_x[-1] + width / 2)
        panel.set_ylim(grid_y[0] - height / 2, grid_y[-1] + height / 2)
        if len(grid_x) <= 12:
            panel.set_xticks(grid_x, [f"{v:.3g}" for v in grid_x] if not x_labels else x_labels)
        if len(grid_y) <= 12 and y_name:
            panel.set_yticks(grid_y, [f"{v:.3g}" for v in grid_y] if not y_labels else y_labels)
    panel.set_xlabel(x_name)
    panel.set_ylabel(y_name or "")
    if x_labels and not grid:
        panel.set_xticks(range(len(x_labels)), x_labels)
    if y_labels and not grid:
        panel.set_yticks(range(len(y_labels)), y_labels)
    if not y_name:
        panel.set_yticks([])


def cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape("" if value is None else str(value))


def write_table(path: Path, stages: list[str], parameters: list[str], rows: list[dict], outcomes: list[str],
                colours: dict) -> Path:
    """Every point: its values, outcome, each stage's status and figures, and a link to its plan."""
    columns = [c for c in (rows[0] if rows else {}) if not c.endswith(".detail") and c not in ("index", "worker", "plan")]
    counts = collections.Counter(outcomes)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["outcome", *columns, "plan"])
    body = []
    for row, name in zip(rows, outcomes):
        details = " | ".join(row[f"{s}.detail"] for s in stages if row.get(f"{s}.detail"))
        link = f'<a href="{html.escape(row["plan"])}">plan</a>' if row.get("plan") else ""
        cells = "".join(f"<td>{cell(row[c])}</td>" for c in columns)
        body.append(f'<tr title="{html.escape(details)}"><td style="background:{colours[name]}33">{html.escape(name)}</td>'
                    f"{cells}<td>{link}</td></tr>")
    summary = ", ".join(f"{n} {html.escape(k)}" for k, n in counts.most_common())
    text = (f"<!doctype html><meta charset=utf-8><title>sweep {html.escape(path.parent.name)}</title>"
            "<style>body{font:13px sans-serif}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:2px 6px;text-align:right}td:first-child{text-align:left}</style>"
            f"<h1>{len(rows)} points: {summary}</h1><img src='{MAP}' style='max-width:100%'>"
            f"<p>Hover a row for the failure's detail. Stages: {html.escape(', '.join(stages))}.</p>"
            f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>")
    path.write_text(text, encoding="utf-8")
    return path
