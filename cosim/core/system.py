"""What is connected to what: components, connections and their checks, made before anything runs."""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from cosim.core.component import Component
from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.experiment import ALGORITHMS, INPUT_APPROXIMATIONS  # noqa: F401  (their home is core.experiment)
from cosim.core.graph import stepping_order
from cosim.core.variables import Variable


@dataclass(frozen=True, slots=True)
class Connection:
    """An output of one component driving an input of another: dst = gain * src + offset."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    gain: float = 1.0
    offset: float = 0.0

    @property
    def has_conversion(self) -> bool:
        return self.gain != 1.0 or self.offset != 0.0

    def __str__(self) -> str:
        conv = f" (x {self.gain:g} + {self.offset:g})" if self.has_conversion else ""
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}{conv}"


def parse_signal(text: str, where: str = "", components: Iterable[str] = ()) -> tuple[str, str]:
    """'component.variable' -> (component, variable); the variable name may itself contain dots.

    A component name may contain dots too (an SSP's nested systems, flattened: 'sub.gain'): the longest of
    `components` the text starts with is the component."""
    text = text.strip()
    known = [n for n in components if "." in n and text.startswith(n + ".")]
    if known:
        comp = max(known, key=len)
        return comp, text[len(comp) + 1:]
    comp, dot, var = text.partition(".")
    if not dot or not comp or not var:
        raise ConfigError(f"{where}{text!r} is not of the form 'component.variable'")
    return comp, var


def parse_connection(text: str, where: str = "") -> tuple[str, str]:
    """'a.y -> b.u' -> ('a.y', 'b.u')."""
    src, arrow, dst = text.partition("->")
    if not arrow:
        raise ConfigError(f"{where}connection {text!r} must read 'source.output -> target.input'")
    return src.strip(), dst.strip()


@dataclass(slots=True)
class Member:
    """A component in a system, with how the master steps it."""

    component: Component
    step_multiplier: int = 1
    input_approximation: str | None = None   # None: the experiment's setting
    event_mode: bool | None = None           # FMI 3.0 event mode; None: the experiment's setting


def check_component_name(name: str, where: str = "") -> None:
    """Refuse a component name that cannot head a column `name.variable` safely: empty, with an empty
    '.'-separated part (dots are allowed: a flattened SSP system's 'sub.gain'), a double quote or a control
    character (a line break splits the CSV header in most tools, a quote needs escaping in every file it is
    written to). A comma is fine: CSV fields are quoted where needed."""
    if not name or "" in name.split(".") or '"' in name or any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        raise ConfigError(f"{where}component name {name!r} must be non-empty, without an empty '.'-separated part, "
                          "'\"', line breaks or other control characters (letters, digits and '_' are safe everywhere)")


@dataclass
class System:
    """Components and connections, with the checks a user needs before a run.

    Build one in code with ``add`` and ``connect``, or load a scenario file (cosim.formats.scenario).
    """

    members: dict[str, Member] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    order: list[str] = field(default_factory=list)   # pinned order inside loops (Gauss-Seidel)

    def add(self, component: Component, step_multiplier: int = 1, input_approximation: str | None = None,
            event_mode: bool | None = None) -> Component:
        name = component.name
        check_component_name(name)
        if name in self.members:
            raise ConfigError(f"component name {name!r} is given twice; each component needs its own name")
        if not isinstance(step_multiplier, int) or isinstance(step_multiplier, bool) or step_multiplier < 1:
            raise ConfigError(f"component {name!r}: step_multiplier must be a whole number >= 1, "
                              f"not {step_multiplier!r}")
        if input_approximation is not None and input_approximation not in INPUT_APPROXIMATIONS:
            raise ConfigError(f"component {name!r}: input_approximation {input_approximation!r} is not one of "
                              f"{INPUT_APPROXIMATIONS}{did_you_mean(input_approximation, INPUT_APPROXIMATIONS)}")
        self.members[name] = Member(component, step_multiplier, input_approximation, event_mode)
        return component

    def component(self, name: str, where: str = "") -> Component:
        try:
            return self.members[name].component
        except KeyError:
            raise ConfigError(f"{where}unknown component {name!r}{did_you_mean(name, self.members)}") from None

    @property
    def components(self) -> list[Component]:
        return [m.component for m in self.members.values()]

    def connect(self, src: str, dst: str, gain: float = 1.0, offset: float = 0.0, where: str = "") -> Connection:
        """Connect 'a.y' to 'b.u' after checking names, causality, type, units and single driver."""
        from_file, where = bool(where), where or f"connection {src} -> {dst}: "
        sc, sv = parse_signal(src, where, self.members)
        dc, dv = parse_signal(dst, where, self.members)
        svar = _variable(self.component(sc, where), sv, where)
        dvar = _variable(self.component(dc, where), dv, where)
        if svar.causality != "output":
            raise ConfigError(f"{where}{src} is {svar.causality!r}, not an output; a connection must start at an "
                              f"output (outputs of {sc!r}: {', '.join(self.component(sc).outputs()) or 'none'})")
        if dvar.causality != "input":
            raise ConfigError(f"{where}{dst} is {dvar.causality!r}, not an input; a connection must end at an "
                              f"input (inputs of {dc!r}: {', '.join(self.component(dc).inputs()) or 'none'})")
        if svar.type != dvar.type and {svar.kind, dvar.kind} != {"integer", "enumeration"}:
            raise ConfigError(f"{where}type mismatch: {src} is {svar.type}, {dst} is {dvar.type}; a connection "
                              "joins variables of the same type, or an integer and an Enumeration (no value is "
                              "converted silently)")
        if svar.kind == "enumeration" and dvar.kind == "integer":
            wide = [f"{n} ({v})" for n, v in svar.items if not dvar.info.lo <= v <= dvar.info.hi]
            if wide:
                raise ConfigError(f"{where}{src} has items {', '.join(wide)} outside {dst}'s {dvar.type} range "
                                  f"[{dvar.info.lo}, {dvar.info.hi}]")
        # a Clock into a Clock: an output clock triggers an input clock (FMI 3.0 event mode, cosim.master.events)
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in (gain, offset)):
            raise ConfigError(f"{where}gain and offset must be finite numbers")
        if (gain != 1.0 or offset != 0.0) and svar.kind != "float":
            raise ConfigError(f"{where}gain/offset only apply to Float64 and Float32 (Real) variables, not {svar.type}")
        if svar.unit and dvar.unit and svar.unit != dvar.unit and gain == 1.0 and offset == 0.0:
            example = (f'{{ from = "{src}", to = "{dst}", gain = 1e-3 }}' if from_file
                       else f'system.connect("{src}", "{dst}", gain=1e-3)')
            raise ConfigError(f"{where}unit mismatch: {src} is in {svar.unit!r}, {dst} in {dvar.unit!r}; give the "
                              f"connection a gain/offset that converts between them, e.g. {example}")
        for c in self.connections:
            if (c.dst, c.dst_var) == (dc, dv):
                raise ConfigError(f"{where}input {dst} is already driven by {c.src}.{c.src_var}; "
                                  "an input takes exactly one connection")
        conn = Connection(sc, sv, dc, dv, float(gain), float(offset))
        self.connections.append(conn)
        return conn

    def edges(self) -> list[tuple[str, str]]:
        return [(c.src, c.dst) for c in self.connections]

    def stepping_order(self) -> tuple[list[str], list[list[str]]]:
        for n in self.order:
            self.component(n, "experiment.order: ")
        return stepping_order(list(self.members), self.edges(), self.order)

    def inputs_of(self, name: str) -> list[Connection]:
        return [c for c in self.connections if c.dst == name]

    def driven_inputs(self) -> set[tuple[str, str]]:
        return {(c.dst, c.dst_var) for c in self.connections}

    def expand(self, patterns: Iterable[str], where: str = "output.variables: ") -> list[tuple[str, str]]:
        """Signal patterns ('plant.*', 'shank.phi', '*.u') -> (component, variable) pairs, outputs for '*'."""
        from fnmatch import fnmatchcase

        result: list[tuple[str, str]] = []
        for pat in patterns:
            cpat, dot, vpat = pat.partition(".")
            if not dot:
                raise ConfigError(f"{where}{pat!r} is not of the form 'component.variable' (wildcards allowed)")
            comps = [n for n in self.members if fnmatchcase(n, cpat)]
            if not comps and any("." in n for n in self.members):   # dotted names (flattened SSP systems)
                exact = [n for n in self.members if pat.startswith(n + ".")]
                if exact:
                    cpat = max(exact, key=len)
                    comps, vpat = [cpat], pat[len(cpat) + 1:]
                else:
                    matched = [(n, v) for n, v in self.all_outputs() if fnmatchcase(f"{n}.{v}", pat)]
                    if not matched:
                        raise ConfigError(f"{where}{pat!r} matches no output"
                                          f"{did_you_mean(pat, [f'{n}.{v}' for n, v in self.all_outputs()])}")
                    result += [m for m in matched if m not in result]
                    continue
            if not comps:
                raise ConfigError(f"{where}{pat!r}: unknown component {cpat!r}{did_you_mean(cpat, self.members)}")
            found = False
            for cname in comps:
                comp = self.members[cname].component
                wild = vpat not in comp.variables and any(ch in vpat for ch in "*?[")
                if not wild:
                    if comp.variable(vpat).kind == "clock":
                        raise ConfigError(f"{where}{cname}.{vpat} is a Clock; clocks cannot be recorded")
                    names = [vpat]
                else:
                    names = [v for v in comp.outputs() if fnmatchcase(v, vpat) and comp.variables[v].kind != "clock"]
                for v in names:
                    found = True
                    if (cname, v) not in result:
                        result.append((cname, v))
            if not found:
                raise ConfigError(f"{where}{pat!r} matches no output")
        return result

    def all_outputs(self) -> list[tuple[str, str]]:
        return [(n, v) for n, m in self.members.items() for v in m.component.outputs()
                if m.component.variables[v].kind != "clock"]


def checked_items(src: Variable, dst: Variable) -> dict[int, str] | None:
    """{value: item name} of the Enumeration `dst`, the values a connection from `src` may carry into it; None
    when `dst` is no Enumeration or every value of `src` is one of them already (an Enumeration with no other
    items). FMI 2.0 passes an Enumeration as an Integer and other masters connect the two: each value is checked."""
    if dst.kind != "enumeration" or not dst.items:
        return None
    allowed = {v: n for n, v in dst.items}
    if src.kind == "enumeration" and src.items and all(v in allowed for _, v in src.items):
        return None
    return allowed


def _variable(comp: Component, name: str, where: str):
    """comp.variable(name), its error prefixed with where the name was written (file and key)."""
    try:
        return comp.variable(name)
    except ConfigError as exc:
        raise ConfigError(f"{where}{exc}") from None
