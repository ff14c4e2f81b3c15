"""A picture of a system: components as boxes with their connected variables, connections as arrows.

The stepping order numbers the boxes, and the loops (strongly connected components, cosim.core.graph)
are coloured. Two renderings of one description: Graphviz DOT text (written by hand, for any
Graphviz tool) and a PNG/SVG/PDF drawn with matplotlib, so no Graphviz binary is needed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from cosim.core.errors import ConfigError
from cosim.core.system import Connection, System

LOOP_COLOURS = ("#d62728", "#9467bd", "#ff7f0e", "#17becf", "#8c564b")
LOOP_FILLS = ("#fde0dd", "#ece2f0", "#fee6ce", "#dff3f5", "#efe4df")
FORMATS = ("dot", "png", "svg", "pdf")


@dataclass
class Picture:
    """What the picture shows: order, loops, and each box's connected inputs and outputs."""

    title: str
    order: list[str]
    loops: list[list[str]]
    connections: list[Connection]
    inputs: dict[str, list[str]]
    outputs: dict[str, list[str]]

    def loop_of(self, name: str) -> int | None:
        return next((k for k, loop in enumerate(self.loops) if name in loop), None)

    def box_label(self, name: str) -> str:
        lines = [f"{self.order.index(name) + 1}. {name}"]
        for head, names in (("in", self.inputs[name]), ("out", self.outputs[name])):
            for k in range(0, len(names), 4):   # four names a line keeps the boxes compact
                lines.append(("in: " if head == "in" else "out: ") * (k == 0) + ", ".join(names[k:k + 4]))
        return "\n".join(lines)


def edge_label(c: Connection) -> str:
    """'y -> u', with the linear conversion when the connection has one."""
    conv = f"\n\u00d7 {c.gain:g} + {c.offset:g}" if c.has_conversion else ""
    return f"{c.src_var} -> {c.dst_var}{conv}"


def describe(system: System, title: str = "") -> Picture:
    order, loops = system.stepping_order()
    inputs: dict[str, list[str]] = {n: [] for n in order}
    outputs: dict[str, list[str]] = {n: [] for n in order}
    for c in system.connections:
        if c.dst_var not in inputs[c.dst]:
            inputs[c.dst].append(c.dst_var)
        if c.src_var not in outputs[c.src]:
            outputs[c.src].append(c.src_var)
    return Picture(title, order, loops, list(system.connections), inputs, outputs)


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def to_dot(pic: Picture) -> str:
    """Graphviz DOT text: one node per component (in stepping order), one edge per connection."""
    lines = [f"digraph {_quote(pic.title or 'system')} {{", "  rankdir=LR;",
             '  node [shape=box, style="rounded,filled", fillcolor="#f0f0f0", fontname="Helvetica"];',
             '  edge [fontname="Helvetica", fontsize=10];']
    for k, loop in enumerate(pic.loops):
        colour = LOOP_COLOURS[k % len(LOOP_COLOURS)]
        lines.append(f"  subgraph cluster_loop{k + 1} {{")
        lines.append(f"    label={_quote(f'loop {k + 1}: ' + ' -> '.join(loop + [loop[0]]))}; color={_quote(colour)};")
        for name in loop:
            lines.append(f"    {_quote(name)} [fillcolor={_quote(LOOP_FILLS[k % len(LOOP_FILLS)])}];")
        lines.append("  }")
    for name in pic.order:
        lines.append(f"  {_quote(name)} [label={_quote(pic.box_label(name))}];")
    for c in pic.connections:
        k = pic.loop_of(c.src)
        colour = f", color={_quote(LOOP_COLOURS[k % len(LOOP_COLOURS)])}" if k is not None and k == pic.loop_of(c.dst) else ""
        lines.append(f"  {_quote(c.src)} -> {_quote(c.dst)} [label={_quote(edge_label(c))}{colour}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _positions(pic: Picture) -> dict[str, tuple[float, float]]:
    """Boxes on a grid in stepping order, left to right and top to bottom, in snake order so neighbours stay close."""
    n = len(pic.order)
    cols = max(1, math.ceil(math.sqrt(n)))
    pos = {}
    for k, name in enumerate(pic.order):
        row, col = divmod(k, cols)
        if row % 2:
            col = cols - 1 - col
        pos[name] = (col * 4.0, -row * 3.0)
    return pos


def draw(pic: Picture, target: Path) -> None:
    """Draw the picture with matplotlib into `target` (its suffix gives the format)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = _positions(pic)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    width, height = max(xs) - min(xs) + 4.0, max(ys) - min(ys) + 3.5
    fig, ax = plt.subplots(figsize=(max(5.0, 1.4 * width), max(3.5, 1.4 * height)))
    ax.set_xlim(min(xs) - 2.0, max(xs) + 2.0)
    ax.set_ylim(min(ys) - 2.2, max(ys) + 1.3)
    ax.set_aspect("equal")
    ax.axis("off")
    boxes = {}
    for name in pic.order:
        k = pic.loop_of(name)
        fill = LOOP_FILLS[k % len(LOOP_FILLS)] if k is not None else "#f0f0f0"
        edge = LOOP_COLOURS[k % len(LOOP_COLOURS)] if k is not None else "#444444"
        boxes[name] = ax.text(*pos[name], pic.box_label(name), ha="center", va="center", fontsize=9, zorder=3,
                              bbox=dict(boxstyle="round,pad=0.5", facecolor=fill, edgecolor=edge, linewidth=1.5))
    pairs: dict[tuple[str, str], list[Connection]] = {}
    labels: list = []
    for c in pic.connections:
        pairs.setdefault((c.src, c.dst), []).append(c)
    for (a, b), conns in pairs.items():
        k = pic.loop_of(a)
        colour = LOOP_COLOURS[k % len(LOOP_COLOURS)] if k is not None and k == pic.loop_of(b) else "#444444"
        label = "\n".join(edge_label(c) for c in conns)
        if a == b:
            x, y = pos[a]
            ax.annotate("", xy=(x + 0.3, y + 0.45), xytext=(x - 0.3, y + 0.45), zorder=2,
                        arrowprops=dict(arrowstyle="-|>", color=colour, connectionstyle="arc3,rad=-1.5"))
            ax.text(x, y + 1.0, label, ha="center", va="bottom", fontsize=7.5, color=colour, zorder=4)
            continue
        rad = 0.2
        (x1, y1), (x2, y2) = pos[a], pos[b]
        ax.annotate("", xy=(x2, y2), xytext=(x1, y1), zorder=2,
                    arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.2, connectionstyle=f"arc3,rad={rad}",
                                    patchA=boxes[a].get_bbox_patch(), patchB=boxes[b].get_bbox_patch()))
        text = ax.text(0.0, 0.0, label, ha="center", va="center", fontsize=7.5, color=colour, zorder=4,
                       bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.8))
        labels.append((text, (x1, y1), (x2, y2), rad))
    legend = [f"loop {k + 1}: " + " -> ".join(loop + [loop[0]]) for k, loop in enumerate(pic.loops)]
    ax.text(min(xs) - 1.9, min(ys) - 2.1, "\n".join(["boxes numbered in stepping order", *legend]),
            fontsize=7, va="bottom", ha="left")
    if pic.title:
        ax.set_title(pic.title)
    fig.tight_layout()
    _place_labels(fig, labels, list(boxes.values()))     # in the final layout: overlaps are measured on the page
    with plt.rc_context({"svg.fonttype": "none", "svg.hashsalt": "cosim"}):   # SVG text stays text; stable ids
        fig.savefig(target, metadata={"Date": None} if target.suffix.lower() in (".svg", ".pdf") else None)
    plt.close(fig)


ALONG = (0.5, 0.38, 0.62, 0.28, 0.72, 0.2, 0.8)   # where on its arrow a label may sit, the middle first


def _place_labels(fig, labels: list, boxes: list) -> None:
    """Put each connection label on its arrow (a quadratic arc, as matplotlib's arc3 draws it) where it covers no box
    and no label placed before it; where every place does, the one covering least."""
    fig.canvas.draw()                       # applies the equal aspect: the transform of the final picture
    renderer = fig.canvas.get_renderer()
    taken = [b.get_bbox_patch().get_window_extent(renderer) for b in boxes]
    for text, (x1, y1), (x2, y2), rad in labels:
        cx, cy = (x1 + x2) / 2 + rad * (y2 - y1), (y1 + y2) / 2 - rad * (x2 - x1)
        best = None
        for s in ALONG:
            text.set_position(((1 - s) ** 2 * x1 + 2 * s * (1 - s) * cx + s ** 2 * x2,
                               (1 - s) ** 2 * y1 + 2 * s * (1 - s) * cy + s ** 2 * y2))
            text.draw(renderer)             # the bbox patch follows the text only once drawn
            extent = text.get_bbox_patch().get_window_extent(renderer)
            covered = sum(_overlap(extent, other) for other in taken)
            if best is None or covered < best[0]:
                best = (covered, text.get_position(), extent)
            if covered == 0:
                break
        text.set_position(best[1])
        taken.append(best[2])


def _overlap(a, b) -> float:
    """The area two display boxes share."""
    return max(0.0, min(a.x1, b.x1) - max(a.x0, b.x0)) * max(0.0, min(a.y1, b.y1) - max(a.y0, b.y0))


def write_picture(system: System, target: str | Path, title: str = "") -> Path:
    """Write the system's picture as .dot, .png, .svg or .pdf (by the suffix of `target`)."""
    target = Path(target)
    fmt = target.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(f"-o {str(target)!r}: the picture's format comes from its suffix: one of "
                          + ", ".join(f".{f}" for f in FORMATS))
    pic = describe(system, title)
    target.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "dot":
        target.write_text(to_dot(pic), encoding="utf-8")
    else:
        draw(pic, target)
    return target


def scenario_picture(scenario_path: str | Path, target: str | Path) -> Path:
    """Build the scenario's system (loads its FMUs, runs nothing) and write its picture."""
    from cosim.formats.load import load_scenario

    sc = load_scenario(scenario_path)
    system = sc.build()
    try:
        return write_picture(system, target, title=Path(scenario_path).stem)
    finally:
        for comp in system.components:
            comp.free()
