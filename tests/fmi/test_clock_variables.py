"""Clock variables of an FMI 3.0 FMU as the engine reads them (the type table's Clock, intervalVariability,
intervalDecimal, shiftDecimal, priority, a clocked variable's clocks) and the clear refusal of a run that would
need the master to tick them outside event mode (the FMU has no event mode). The FMU is tests/fmus/counter (FMI
3.0) with clocks added to its modelDescription.
"""
from __future__ import annotations

from patched_fmus import patch_model_description

from cosim.cli import main
from cosim.fmi.cosimulation import FMUComponent

CLOCKS = (b'    <Clock name="tick" valueReference="20" causality="input" variability="discrete" '
          b'intervalVariability="constant" intervalDecimal="0.25" shiftDecimal="0.05" priority="1"/>\n'
          b'    <Clock name="done" valueReference="21" causality="output" variability="discrete" '
          b'intervalVariability="triggered"/>\n'
          b'    <Int32 name="ticks" valueReference="22" causality="output" variability="discrete" clocks="20" '
          b'initial="exact" start="0"/>\n  </ModelVariables>')


def with_clocks(build_test_fmu, out, input_clock: bool = True):
    def edit(data: bytes) -> bytes:
        clocks = CLOCKS if input_clock else CLOCKS.replace(b'    <Clock name="tick"', b'    <Clock name="tick_"', 1) \
            .replace(b'causality="input"', b'causality="output"', 1).replace(b' priority="1"', b"")
        data = data.replace(b"  </ModelVariables>", clocks, 1)
        outputs = [b"21", b"22"] if input_clock else [b"20", b"21", b"22"]
        calculated = [b"21"] if input_clock else [b"20", b"21"]
        structure = b"".join(b'    <Output valueReference="%s"/>\n' % vr for vr in outputs)
        structure += b"".join(b'    <InitialUnknown valueReference="%s"/>\n' % vr for vr in calculated)
        return data.replace(b'    <InitialUnknown valueReference="1"/>',
                            structure + b'    <InitialUnknown valueReference="1"/>', 1)
    return patch_model_description(build_test_fmu("counter", "3.0"), out, edit)


def test_clocks_are_read_with_their_attributes(build_test_fmu, tmp_path):
    comp = FMUComponent("c", with_clocks(build_test_fmu, tmp_path / "clocked.fmu"))
    tick, done, ticks = (comp.variable(n) for n in ("tick", "done", "ticks"))
    assert (tick.type, tick.kind, tick.causality) == ("Clock", "clock", "input")
    assert (tick.extra["interval_variability"], tick.extra["interval"], tick.extra["shift"],
            tick.extra["priority"]) == ("constant", 0.25, 0.05, 1)
    assert done.extra["interval_variability"] == "triggered" and "interval" not in done.extra
    assert ticks.extra["clocks"] == ["tick"]
    comp.free()


def test_a_run_that_would_need_an_input_clock_ticked_is_refused(build_test_fmu, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\n[components.c]\n'
                    f'fmu = "{with_clocks(build_test_fmu, tmp_path / "clocked.fmu")}"\n')
    for command in ("validate", "run"):
        assert main([command, str(path), *(["-o", str(tmp_path / "o.csv")] if command == "run" else [])]) == 2
        err = capsys.readouterr().err
        assert ("component 'c' has input clocks: tick (intervalVariability constant, interval 0.25 s). Clocks are "
                "ticked in FMI 3.0 event mode only ([experiment] event_mode = true)") in err


def test_output_clocks_alone_run_with_a_note(build_test_fmu, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 0.3\nstep = 0.1\n[components.c]\n'
                    f'fmu = "{with_clocks(build_test_fmu, tmp_path / "out.fmu", input_clock=False)}"\n'
                    '[output]\nvariables = ["c.count"]\n')   # the binary has no `ticks` (the XML is patched)
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv")]) == 0
    assert "note: c: output clocks not read (clocks are ticked in event mode only): tick_ (intervalVariability constant, " \
           "interval 0.25 s); done (intervalVariability triggered)" in capsys.readouterr().out
