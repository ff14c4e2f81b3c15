"""`cosim run` and `cosim validate`: a scenario (TOML or SSP) run to its CSV, or checked without stepping."""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from functools import partial
from pathlib import Path

from cosim.cli.options import (EXIT_TIMEOUT, add_compiled, add_set, expect_kind, not_an_input, output_file,
                               overrides_from, plural, progress, shown)
from cosim.core.errors import ConfigError
from cosim.fmi import call_log


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("run", help="run a scenario and write its CSV")
    r.add_argument("scenario", help="scenario file (.toml), an SSP package (.ssp, .ssd, or its folder), or an FMU "
                   "(.fmu: run alone on its DefaultExperiment, as fmpy simulate does)")
    r.add_argument("-o", "--output", help="CSV file (default: the scenario's [output] csv, else "
                   "results/NAME.csv next to the scenario file; the same rule for .toml and .ssp)")
    add_set(r)
    r.add_argument("--stop-time", type=float, metavar="SECONDS",
                   help="end the run here instead of the scenario's [experiment] stop; later events are dropped")
    r.add_argument("--plot", action="store_true",
                   help="also draw every recorded signal against time, into the CSV's name with .png")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--isolate-all", action="store_true",
                   help="run every co-simulation FMU in its own worker process (a crash or hang becomes an error "
                   "message); model-exchange FMUs stay in the master process, with a note")
    r.add_argument("--timeout", type=float, metavar="SECONDS",
                   help=f"wall-clock limit of the command, loading included; past it the run stops, rows kept, "
                   f"exit {EXIT_TIMEOUT}")
    r.add_argument("--real-time", action="store_true",
                   help="pace the run by the wall clock, as fast as real time; late steps are counted in the summary "
                   "(also [experiment] real_time)")
    r.add_argument("--real-time-factor", type=float, metavar="FACTOR",
                   help="pace the run FACTOR times as fast as real time (--real-time=FACTOR and --real-time FACTOR "
                   "say the same)")
    r.add_argument("--no-native", action="store_true",
                   help="run the compiled Python step instead of the native kernel ([experiment] native = false)")
    r.add_argument("--record", action="append", metavar="PATTERN",
                   help="record these signals instead of [output] variables: shell patterns over component.variable "
                   "(repeatable or comma-separated; 'plant.*', 'sub.*.y')")
    r.add_argument("--log-fmi-calls", action="store_true",
                   help="write every FMI call with its arguments and status to the CSV's name with .fmi.log "
                   "([output] fmi_log = true); every executor logs the same calls")
    add_compiled(r)
    add_no_validate(r)
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks, and run the readable (interpreted) step; the CSV is the same")
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="check a scenario without running it")
    v.add_argument("scenario", help="scenario file (.toml), an SSP package, or an FMU (.fmu)")
    add_set(v, "override a parameter, as cosim run --set (repeatable)")
    v.add_argument("--isolate-all", action="store_true", help="check the scenario with every FMU isolated")
    add_compiled(v)
    add_no_validate(v)
    v.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    v.set_defaults(func=cmd_validate)


def real_time_spelling(argv: list[str]) -> list[str]:
    """The value spellings of --real-time as --real-time-factor: `--real-time=2`, and `--real-time 2` when a number
    follows. A bare --real-time takes no value, so `cosim run --real-time x.toml` keeps x.toml as the scenario."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg.startswith("--real-time="):
            out.append("--real-time-factor=" + arg.partition("=")[2])
        elif arg == "--real-time" and i + 1 < len(argv) and _number(argv[i + 1]):
            out += ["--real-time-factor", argv[i + 1]]
            i += 1
        else:
            out.append(arg)
        i += 1
    return out


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return not Path(text).exists()


def cmd_run(args: argparse.Namespace) -> int:
    from cosim.core.interrupts import exit_code
    from cosim.master.timeout import RunTimeout, WallClockLimit

    expect_kind(args.scenario, "run")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ConfigError(f"--timeout {args.timeout!r}: give a positive, finite number of seconds (no --timeout: "
                          "no limit)")
    limit = WallClockLimit(args.timeout, time.perf_counter())      # loading many FMUs counts too
    limit.arm()
    try:
        sc, csv, execution = _prepare(args, limit.since)
    except RunTimeout as exc:
        print(f"error: {exc} while loading {args.scenario} (--timeout)", file=sys.stderr)
        return EXIT_TIMEOUT
    finally:
        limit.disarm()
    if args.plot:                     # the units and the step-drawn signals, read before the components are freed
        from cosim.studies.plots import signal_kinds

        kinds = signal_kinds(execution.system.components)
    ok = interrupted = False
    size = _projected_size(sc, execution)
    if size:
        print(f"note: {size}", file=sys.stderr)
    calls = sc.fmi_log_path(csv) if args.log_fmi_calls or sc.output.fmi_log else None
    try:
        result = execution.execute()
        ok = True
    except KeyboardInterrupt as exc:      # Ctrl-C, SIGTERM, SIGHUP, --timeout: the rows so far are kept
        interrupted = True
        print(f"error: {exc} (--timeout)" if isinstance(exc, RunTimeout) else
              str(exc) or "interrupted", file=sys.stderr)
        return exit_code(exc)
    finally:
        rows = execution.recorder.rows_written
        if (rows or interrupted) and not ok and execution.result.terminated is None:
            why = "the interruption" if interrupted else "the failure"
            print(f"{plural(rows, 'row')} computed before {why} {'is' if rows == 1 else 'are'} in {csv}",
                  file=sys.stderr)
        if not ok:      # what the summary would have said (the stepping path, the FMUs' warnings) helps here too
            for note in _notes(sc, execution, execution.result):
                print(f"note: {note}", file=sys.stderr)
    _summary(args.scenario, sc, execution, result, csv)
    if calls is not None:
        print(f"  FMI calls -> {shown(calls)}")
    if args.plot:
        from cosim.studies.plots import plot_csv

        print(f"  plot -> {shown(plot_csv(csv, units=kinds[0], steps=kinds[1]))}")
    return 0


def _prepare(args: argparse.Namespace, since: float | None):
    """The scenario, its CSV path and its execution, with the command line's options applied (the time limit
    counting from `since`)."""
    from cosim.formats.load import load
    from cosim.master.execution import ExecutionOptions

    sc = load(args.scenario, overrides=overrides_from(args), stop_time=args.stop_time,
              isolate=True if args.isolate_all else None, compiled=args.compiled_components)
    _command_line_options(sc, args)
    csv = Path(args.output) if args.output else sc.csv_path()
    csv = not_an_input(output_file(csv, "-o" if args.output else "[output] csv", ".csv"), sc.input_files(),
                        "-o" if args.output else "[output] csv")
    factor = args.real_time_factor if args.real_time_factor is not None else 1.0 if args.real_time else None
    if factor is not None:
        if not (math.isfinite(factor) and factor > 0):
            raise ConfigError(f"--real-time {factor!r}: give a positive factor (1 = real time, 2 = twice as fast)")
        sc.experiment = dataclasses.replace(sc.experiment, real_time=factor)
    # --debug: the interpreted step, the same plan with readable tracebacks
    calls = partial(call_log.recording, sc.fmi_log_path(csv)) if args.log_fmi_calls else None
    options = ExecutionOptions(debug=args.debug, native=not args.no_native, timeout=args.timeout,
                               timeout_since=since, context=calls)
    return sc, csv, sc.execution(csv=csv, progress=progress(args.quiet), keep=False, options=options)


def add_no_validate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-validate", action="store_true",
                        help="load every FMU without fmpy's model-description validation (as validate = false "
                        "per component; for an SSP's FMUs with a harmless schema deviation)")


def _command_line_options(sc, args: argparse.Namespace) -> None:
    """--no-validate and --record, applied to the loaded scenario (TOML or SSP alike)."""
    if args.no_validate:
        for spec in sc.components.values():
            spec.validate = False
    record = getattr(args, "record", None)
    if record:
        patterns = [p.strip() for arg in record for p in arg.split(",")]
        if not all(patterns):
            raise ConfigError(f"--record {','.join(record)!r}: an empty pattern; give component.variable patterns")
        sc.output = dataclasses.replace(sc.output, variables=patterns, where="--record: ")


def _notes(sc, execution, result) -> list[str]:
    """The scenario's and the run's notes, once each, then the warnings each component logged."""
    warned = (comp.warnings_note() for comp in execution.system.components)
    return [*dict.fromkeys(sc.notes + result.notes), *filter(None, warned)]


def _summary(path: str, sc, execution, result, csv: Path) -> None:
    exp = sc.experiment
    sim = exp.stop - exp.start
    control = exp.step_control
    step = (f"variable step {control.min_step:g} .. {control.max_step:g} s" if control is not None
            else f"step {exp.step:g} s")
    print(f"{Path(path).name}: {plural(len(execution.system.members), 'component')}, "
          f"{plural(len(execution.system.connections), 'connection')}, {exp.algorithm}, {step}, "
          f"{exp.start:g} .. {exp.stop:g} s")
    speed = (f"{_factor(sim / result.wall_time)} real time" if result.wall_time >= 0.01
             else "too short to time")   # below 10 ms the factor is timer noise
    print(f"  {plural(result.steps, 'step')} in {result.wall_time:.2f} s wall ({speed})"
          f"; {plural(result.rows, 'row')} x {plural(len(execution.recorder.columns), 'column')} -> {shown(csv)}")
    print("  components: " + ", ".join(_variants(sc, execution)))
    for note in _notes(sc, execution, result):
        print(f"  note: {note}")


def _variants(sc, execution) -> list[str]:
    """'name kind' per component: FMU, data, compiled, or Python (noting an unchosen compiled variant)."""
    from cosim.formats.variants import describe

    system = execution.system
    return [f"{name} {describe(spec, system.component(name))}" for name, spec in sc.components.items()
            if name in system.members]


LARGE_CSV = 1e9      # bytes: a CSV this large is probably not meant (a step of 1e-9 s, every = 1)


def _projected_size(sc, execution) -> str | None:
    """A note when the CSV of the run would be above LARGE_CSV bytes (rows x columns x the digits of a value)."""
    recorder = execution.recorder
    if recorder is None:
        return None
    rows = sc.experiment.n_steps // recorder.every + 1
    size = rows * len(recorder.columns) * (recorder.precision + 7)
    if size < LARGE_CSV:
        return None
    return (f"the CSV will hold about {rows:.3g} rows x {len(recorder.columns)} columns, some {size / 1e9:.3g} GB: "
            "a larger step, [output] every = k (every k-th step) or fewer [output] variables make it smaller")


def _factor(ratio: float) -> str:
    """Simulated over wall time, in two significant digits below 10 (0.004x, not 0.0x) and whole above."""
    return f"{ratio:.0f}x" if ratio >= 10 else f"{ratio:.2g}x"


def cmd_validate(args: argparse.Namespace) -> int:
    """Every check `run` makes before its first step (the run is prepared and initialised, not stepped)."""
    from cosim.formats.load import load

    expect_kind(args.scenario, "validate")
    sc = load(args.scenario, overrides=overrides_from(args), isolate=True if args.isolate_all else None,
              compiled=args.compiled_components)
    _command_line_options(sc, args)
    execution = sc.execution(csv=False, keep=False)
    result = execution.validate()
    system = execution.system
    order, cycles = system.stepping_order()
    print(f"{args.scenario}: OK")
    print(f"  components ({len(order)}), stepping order: {' -> '.join(order)}")
    c = sc.experiment.coupling
    iterated = (f" (iterated: {c.acceleration}, tolerance {c.tolerance:g}, at most {c.max_iterations} tries)"
                if c is not None and c.iterate else "")
    for cyc in cycles:
        print(f"  loop: {' -> '.join(cyc + [cyc[0]])}{iterated}")
    print(f"  connections: {len(system.connections)}; steps: {sc.experiment.n_steps} of {sc.experiment.step:g} s"
          f"; algorithm: {sc.experiment.algorithm}")
    control = sc.experiment.step_control
    if control is not None:
        print(f"  step control: method {control.method}, tolerance {control.tolerance:g}, step "
              f"{control.min_step:g} .. {control.max_step:g} s (the steps above: the initial step)")
    for note in [*result.notes, *filter(None, [_projected_size(sc, execution)])]:
        print(f"  note: {note}")
    return 0
