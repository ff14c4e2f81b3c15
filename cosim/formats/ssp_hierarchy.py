"""A flat system with dotted component names (``sub.g``, what importing a nested SSP gives) written back as
nested ``ssd:System`` elements, the way the package came.

Component ``sub.g`` becomes element ``g`` of system ``sub``. A connection between components of different
systems is routed through system connectors: up from the source through an output connector of each system it
leaves, down to the target through an input connector of each system it enters (a connector is named after
what it carries, relative to its system: ``g.y`` on ``sub``). The connection's linear transformation sits on
the one link in the innermost system holding both ends, so importing the package again composes it back to
the same numbers. A scenario whose names have no dots (or where a component's name is also a system's path)
is written as one flat system.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any
from xml.sax.saxutils import quoteattr


def nested(names: Iterable[str]) -> bool:
    """Whether the component names form a hierarchy that can be written as nested systems."""
    names = set(names)
    systems = {".".join(n.split(".")[:i]) for n in names for i in range(1, n.count(".") + 1)}
    return bool(systems) and not systems & names


def parent(name: str) -> str:
    return name.rpartition(".")[0]


def local(name: str) -> str:
    return name.rpartition(".")[2]


class Routes:
    """The connectors every system needs and the connections inside each system (path '' is the root)."""

    def __init__(self) -> None:
        self.connectors: dict[str, dict[str, str]] = defaultdict(dict)     # system -> connector -> XML
        self.connections: dict[str, list[str]] = defaultdict(list)        # system -> ssd:Connection XML
        self._outputs: set[tuple[str, str]] = set()

    def add(self, c: Any, src_var: str, dst_var: str, type_xml: str, flat: bool) -> None:
        """Route connection `c` (src_var, dst_var: the FMU names), its connector type `type_xml`."""
        transform = (f'<ssc:LinearTransformation factor="{c.gain!r}" offset="{c.offset!r}"/>'
                     if c.has_conversion else "")
        if flat:
            self._link("", c.src, src_var, c.dst, dst_var, transform)
            return
        top = _common(parent(c.src), parent(c.dst))
        at, elem, conn = parent(c.src), local(c.src), src_var
        while at != top:                    # up: out through each system the source sits in
            name = f"{c.src[len(at) + 1:]}.{src_var}"
            if (at, name) not in self._outputs:
                self._outputs.add((at, name))
                self.connectors[at][name] = _connector(name, "output", type_xml)
                self._link(at, elem, conn, None, name, "")
            at, elem, conn = parent(at), local(at), name
        down = [s for s in _ancestors(parent(c.dst)) if len(s) > len(top)]
        for child in down:                  # down: in through each system the target sits in
            name = f"{c.dst[len(child) + 1:]}.{dst_var}"
            self.connectors[child][name] = _connector(name, "input", type_xml)
            self._link(at, elem, conn, local(child), name, transform if at == top else "")
            at, elem, conn = child, None, name
        self._link(at, elem, conn, local(c.dst), dst_var, transform if at == top else "")

    def _link(self, system: str, start: str | None, start_conn: str, end: str | None, end_conn: str,
              transform: str) -> None:
        attrs = (f"startElement={quoteattr(start)} " if start else "") + f"startConnector={quoteattr(start_conn)} " \
            + (f"endElement={quoteattr(end)} " if end else "") + f"endConnector={quoteattr(end_conn)}"
        self.connections[system].append(f"<ssd:Connection {attrs}>{transform}</ssd:Connection>" if transform
                                        else f"<ssd:Connection {attrs}/>")


def system_lines(name: str, path: str, components: Mapping[str, list[str]], routes: Routes,
                 depth: int = 1) -> list[str]:
    """The ssd:System at `path` (its connectors, elements and connections), indented for `depth`."""
    ind = "  " * depth
    lines = [f"{ind}<ssd:System name={quoteattr(name)}>"]
    if routes.connectors.get(path):
        lines += [f"{ind}  <ssd:Connectors>", *(f"{ind}    {x}" for x in routes.connectors[path].values()),
                  f"{ind}  </ssd:Connectors>"]
    lines.append(f"{ind}  <ssd:Elements>")
    done: set[str] = set()
    for comp, element in components.items():
        if parent(comp) == path:
            lines += [("  " * (depth - 1)) + line for line in element]
            continue
        if not comp.startswith(path + "." if path else ""):
            continue
        rest = comp[len(path) + 1:] if path else comp
        sub = (f"{path}." if path else "") + rest.split(".")[0]
        if sub not in done:
            done.add(sub)
            lines += system_lines(local(sub), sub, components, routes, depth + 2)
    lines.append(f"{ind}  </ssd:Elements>")
    if routes.connections.get(path):
        lines += [f"{ind}  <ssd:Connections>", *(f"{ind}    {x}" for x in routes.connections[path]),
                  f"{ind}  </ssd:Connections>"]
    return lines + [f"{ind}</ssd:System>"]


def _connector(name: str, kind: str, type_xml: str) -> str:
    return f"<ssd:Connector name={quoteattr(name)} kind=\"{kind}\">{type_xml}</ssd:Connector>"


def _ancestors(path: str) -> list[str]:
    """'a.b.c' -> ['a', 'a.b', 'a.b.c'] ('' -> [])."""
    parts = path.split(".") if path else []
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _common(a: str, b: str) -> str:
    """The innermost system holding both system paths."""
    out: list[str] = []
    for x, y in zip(a.split(".") if a else [], b.split(".") if b else []):
        if x != y:
            break
        out.append(x)
    return ".".join(out)
