"""The `cosim` command: run, validate, inspect, plot, build-fmus, report, sweep, export-ssp, export-fmu."""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import traceback
from pathlib import Path

from cosim.core.errors import ComponentError, ConfigError, CosimError

EXIT_FAILURE = 1     # a run failed (component error); rows computed so far are kept
EXIT_BAD_INPUT = 2   # a scenario, FMU or argument is wrong; nothing ran
DEFAULT_REPORT_SPEC = Path(__file__).resolve().parents[2] / "scenarios" / "paper_report.toml"


def _shown(path: str | Path) -> str:
    """A path as the user should read it: 'scenarios/../results/x.csv' -> 'results/x.csv'."""
    return os.path.normpath(path)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _progress(quiet: bool) -> bool:
    """A progress bar only on a terminal: in a log file its redraws are noise."""
    return not quiet and sys.stderr.isatty()


@contextlib.contextmanager
def _bars_only_on_a_terminal():
    """Off a terminal, tqdm bars drawn by library code are disabled (TQDM_DISABLE); its other messages stay."""
    if sys.stderr.isatty() or "TQDM_DISABLE" in os.environ:
        yield
        return
    os.environ["TQDM_DISABLE"] = "1"
    try:
        yield
    finally:
        del os.environ["TQDM_DISABLE"]


def _output_file(path: str | Path, option: str = "-o", suffix: str = "") -> Path:
    """Refuse an output file that names a folder or lies under a file, before anything runs."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {_shown(path)}: is a folder; give a file name in it, e.g. "
                          f"{_shown(path / 'out')}{suffix}")
    _parent_not_a_file(path, option)
    return path


def _output_dir(path: str | Path, option: str = "-o") -> Path:
    """Refuse an output folder that is an existing file or lies under one."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {_shown(path)}: is a file; give a folder (it is created if missing)")
    _parent_not_a_file(path, option)
    return path


def _parent_not_a_file(path: Path, option: str) -> None:
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{option} {_shown(path)}: {_shown(parent)} is a file, not a folder")
            return


def _expect_kind(path: str, command: str) -> None:
    """`cosim run` on a sweep file or `cosim sweep` on a scenario: say what the file is and which command runs it."""
    from cosim.formats.scenario import read_toml

    if not path.lower().endswith(".toml") or not Path(path).is_file():
        return
    try:
        data = read_toml(Path(path))
    except ConfigError:
        return                       # the command's own loader reports it
    if command == "sweep" and "components" in data:
        raise ConfigError(f"{_shown(path)}: is a scenario (it has [components]), not a sweep file; run it with: "
                          f"cosim run {path}")
    if command != "sweep" and "components" not in data and isinstance(data.get("scenario"), str):
        raise ConfigError(f"{_shown(path)}: is a sweep file (it names a base scenario), not a scenario; run it "
                          f"with: cosim sweep {path}")


EXIT_TIMEOUT = 124   # `cosim run --timeout`: the run reached its wall-clock limit; rows computed so far are kept


def _overrides(pairs: list[str], form: str = "component.variable=value") -> dict:
    """--set options: kept with their text for a scenario (its messages name the option), plain values else."""
    from cosim.formats.scenario import parse_set

    options = parse_set(pairs, form)
    return options if form == "component.variable=value" else {k: o.value for k, o in options.items()}


def cmd_run(args: argparse.Namespace) -> int:
    from cosim.master.execution import RunTimeout
    from cosim.formats.scenario import load_scenario

    _expect_kind(args.scenario, "run")
    sc = load_scenario(args.scenario, overrides=_overrides(args.set), stop_time=args.stop_time,
                       isolate=True if args.isolate_all else None)
    csv = Path(args.output) if args.output else sc.csv_path()
    csv = _output_file(csv, "-o" if args.output else "[output] csv", ".csv")
    if args.timeout is not None and not args.timeout > 0:
        raise ConfigError(f"--timeout {args.timeout!r}: give a positive number of seconds")
    execution = sc.execution(csv=csv, progress=_progress(args.quiet), keep=False)
    execution.timeout = args.timeout
    try:
        result = execution.execute()
    except RunTimeout as exc:
        print(f"error: {exc} (--timeout)", file=sys.stderr)
        return EXIT_TIMEOUT
    finally:
        rows = execution.recorder.rows_written
        if rows and execution.result.steps < sc.experiment.n_steps and execution.result.terminated is None:
            print(f"{rows} rows computed before the failure are in {csv}", file=sys.stderr)
    exp = sc.experiment
    sim = exp.stop - exp.start
    print(f"{Path(args.scenario).name}: {_plural(len(execution.system.members), 'component')}, "
          f"{_plural(len(execution.system.connections), 'connection')}, {exp.algorithm}, step {exp.step:g} s, "
          f"{exp.start:g} .. {exp.stop:g} s")
    speed = (f"{sim / result.wall_time:.1f}x real time" if result.wall_time >= 0.01
             else "too short to time")   # below 10 ms the factor is timer noise
    print(f"  {_plural(result.steps, 'step')} in {result.wall_time:.2f} s wall ({speed})"
          f"; {_plural(result.rows, 'row')} x {_plural(len(execution.recorder.columns), 'column')} -> {_shown(csv)}")
    for note in dict.fromkeys(sc.notes + result.notes):   # once each, wherever the execution puts them
        print(f"  note: {note}")
    for comp in execution.system.components:
        warned = getattr(comp, "warnings_note", None)
        if warned is not None and warned():
            print(f"  note: {warned()}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Every check `run` makes before its first step (the run is prepared and initialised, not stepped)."""
    from cosim.formats.scenario import load_scenario

    _expect_kind(args.scenario, "validate")
    sc = load_scenario(args.scenario, overrides=_overrides(args.set), isolate=True if args.isolate_all else None)
    execution = sc.execution(csv=False, keep=False)
    result = execution.validate()
    system = execution.system
    order, cycles = system.stepping_order()
    print(f"{args.scenario}: OK")
    print(f"  components ({len(order)}), stepping order: {' -> '.join(order)}")
    for cyc in cycles:
        print(f"  loop: {' -> '.join(cyc + [cyc[0]])}")
    print(f"  connections: {len(system.connections)}; steps: {sc.experiment.n_steps} of {sc.experiment.step:g} s"
          f"; algorithm: {sc.experiment.algorithm}")
    for note in result.notes:
        print(f"  note: {note}")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    path = args.fmu
    if path.startswith("builtin:"):
        from fmus.build import builtin_fmu

        path = str(builtin_fmu(path.removeprefix("builtin:"), args.fmi_version))
    import fmpy

    from cosim.fmi.cosimulation import _variables, interfaces, unsupported_interface
    from cosim.fmi.model_exchange import open_fmu   # model-exchange-only FMUs are inspected through the ME wrapper

    try:
        md = fmpy.read_model_description(path, validate=False)
    except Exception:
        md = None   # open_fmu explains what is wrong with the archive
    runnable = md is None or md.coSimulation is not None or md.modelExchange is not None
    comp = open_fmu("fmu", path, validate=not args.no_validate) if runnable else None
    md = comp.model_description if comp is not None else md
    print(f"{path}")
    print(f"  model: {md.modelName}  FMI {md.fmiVersion}  generated by {md.generationTool or '?'}")
    if md.description:
        print(f"  description: {md.description}")
    print(f"  interfaces: {', '.join(interfaces(md))}")
    if comp is None:
        print(f"  cannot run: {unsupported_interface('fmu', path, md).split('; ', 1)[-1]}")
        variables = _variables(md, md.fmiVersion.startswith("3"))
    else:
        caps = comp.capabilities
        flags = {"get/set state": caps.can_get_set_state, "interpolate inputs": caps.can_interpolate_inputs,
                 "max output derivative order": caps.max_output_derivative_order,
                 "variable step": caps.can_handle_variable_step}
        if caps.fixed_internal_step is not None:
            flags["fixed internal step"] = f"{caps.fixed_internal_step:g} s"
        print("  capabilities: " + ", ".join(f"{k}: {'yes' if v is True else 'no' if v is False else v}"
                                              for k, v in flags.items()))
        variables = comp.variables
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        print(f"  default experiment: start {de.startTime}, stop {de.stopTime}, step {de.stepSize}")
    rows = [("name", "causality", "variability", "type", "unit", "start", "description")]
    for v in variables.values():
        rows.append((v.name, v.causality, v.variability, v.extra.get("fmi_type", v.type), v.unit,
                     "" if v.start is None else f"{v.start:g}" if isinstance(v.start, float) else str(v.start),
                     v.description))
    widths = [max(len(r[i]) for r in rows) for i in range(6)]
    for r in rows:
        print("  " + "  ".join(r[i].ljust(widths[i]) for i in range(6)) + "  " + r[6])
    if comp is not None:
        comp.free()
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from cosim.studies.plots import check_image_path, plot_csv, scenario_units

    output = _output_file(args.output, suffix=".png") if args.output else None
    if output is not None:
        check_image_path(output)       # before the scenario is built for its units
    units = scenario_units(Path(args.scenario)) if args.scenario else None
    out = plot_csv(Path(args.csv), args.signals, output, units=units, overlay=args.overlay)
    print(f"wrote {_shown(out)}")
    return 0


def cmd_build_fmus(args: argparse.Namespace) -> int:
    from fmus.build import build_all

    for path in build_all(fmi_versions=tuple(args.fmi_version), force=args.force):
        print(path)
    from fmus.renamed import external_servo_fmu

    for version in args.fmi_version:
        print(external_servo_fmu(version))
    return 0


def cmd_export_ssp(args: argparse.Namespace) -> int:
    from cosim.formats.scenario import load_scenario
    from cosim.formats.ssp_import import export_ssp

    sc = load_scenario(args.scenario, overrides=_overrides(args.set))
    out = export_ssp(sc, _output_file(args.output, suffix=".ssp"), parameter_values="ssv" if args.ssv else "inline",
                     python_fmus=args.python_fmus)
    print(f"wrote {_shown(out)} ({_plural(len(sc.components), 'component')}, "
          f"{_plural(len(sc.connections), 'connection')})")
    return 0


def cmd_export_fmu(args: argparse.Namespace) -> int:
    from cosim.formats.fmu_export import export_component

    out = export_component(args.component, _output_file(args.output, suffix=".fmu"),
                           parameters=_overrides(args.set, "param=value"))
    print(f"wrote {out}")
    return 0


def cmd_graph(args: argparse.Namespace) -> int:
    from cosim.formats.diagram import scenario_picture

    print(f"wrote {scenario_picture(args.scenario, Path(args.output))}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from cosim.studies.sweep import load_sweep, run_sweep

    _expect_kind(args.sweep, "sweep")
    sweep = load_sweep(args.sweep)
    out = Path(args.output) if args.output else sweep.out_dir()
    if out is None:
        out = Path("results") / "sweeps" / Path(args.sweep).stem
    out = _output_dir(out, "-o" if args.output else "output")
    workers = args.workers if args.workers is not None else max(1, min(len(sweep.design()), os.cpu_count() or 1))
    with _bars_only_on_a_terminal():   # the bar's redraws would fill a log; "N runs already finished" stays
        summary = run_sweep(sweep, out_dir=out, workers=workers, scheduler=args.scheduler,
                            progress=not args.quiet, retry_failed=args.retry_failed, timeout=args.timeout,
                            keep_stale=args.keep_stale)
    failed = summary[summary["status"] != "ok"]
    where = args.scheduler or f"{workers} local worker{'s' if workers > 1 else ''}"
    stale = f", {summary.attrs['stale']} stale reran" if summary.attrs.get("stale") else ""
    print(f"{Path(args.sweep).name}: {len(summary)} runs ({len(summary) - len(failed)} ok, {len(failed)} failed"
          f"{stale}) on {where} -> {out / 'summary.csv'}")
    for _, row in failed.head(5).iterrows():
        print(f"  case {row['case']} {row['status']}: {row['error']}")
    if len(failed) > 5:
        print(f"  ... and {len(failed) - 5} more (column 'error' of the summary)")
    return EXIT_FAILURE if len(failed) == len(summary) and len(summary) else 0


def cmd_report(args: argparse.Namespace) -> int:
    from exo.report import make_report

    spec = Path(args.spec) if args.spec else DEFAULT_REPORT_SPEC
    if not spec.is_file():
        raise ConfigError(f"report spec not found: {_shown(spec)!r}" + (
            "" if args.spec else " (the default spec ships with the repository's scenarios/; give a spec path)"))
    out = _output_dir(args.output)
    if not args.quiet:
        print(f"report: running the scenarios of {_shown(spec)}{' (quick)' if args.quick else ''} into "
              f"{_shown(out)}; this takes {'seconds' if args.quick else 'about a minute'} ...", file=sys.stderr)
    with _Elapsed(enabled=_progress(args.quiet), label="report"):
        md = make_report(spec, out, quick=args.quick, scheduler=args.scheduler, resume=args.resume)
    print(f"report: {_shown(md)}")
    return 0


class _Elapsed:
    """On a terminal, a line showing the seconds elapsed of a long call that reports no progress of its own."""

    def __init__(self, enabled: bool, label: str) -> None:
        import threading

        self.enabled, self.label, self.stop = enabled, label, threading.Event()
        self.thread = threading.Thread(target=self._tick, daemon=True)

    def _tick(self) -> None:
        import time

        t0 = time.monotonic()
        while not self.stop.wait(1.0):
            print(f"\r{self.label}: {time.monotonic() - t0:.0f} s", end="", file=sys.stderr, flush=True)
        print("\r\033[K", end="", file=sys.stderr, flush=True)

    def __enter__(self) -> "_Elapsed":
        if self.enabled:
            self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.stop.set()
            self.thread.join()


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("exo-cosim")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Fixed-step co-simulation of FMUs and Python components.")
    p.add_argument("--debug", action="store_true", help="show tracebacks (also after the sub-command)")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scenario and write its CSV")
    r.add_argument("scenario", help="scenario file (.toml), or an SSP package (.ssp, .ssd, or its folder)")
    r.add_argument("-o", "--output", help="CSV file (default: the scenario's [output] csv, else "
                   "results/NAME.csv next to the scenario file; the same rule for .toml and .ssp)")
    r.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", help="override a parameter (repeatable)")
    r.add_argument("--stop-time", type=float, metavar="SECONDS",
                   help="end the run here instead of the scenario's [experiment] stop; later events are dropped")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--isolate-all", action="store_true",
                   help="run every co-simulation FMU in its own worker process (a crash or hang becomes an error "
                   "message); model-exchange FMUs stay in the master process, with a note")
    r.add_argument("--timeout", type=float, metavar="SECONDS",
                   help=f"wall-clock limit of the run; past it the run stops, rows kept, exit {EXIT_TIMEOUT}")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="check a scenario without running it")
    v.add_argument("scenario", help="scenario file (.toml), or an SSP package")
    v.add_argument("--set", action="append", metavar="COMP.VAR=VALUE",
                   help="override a parameter, as cosim run --set (repeatable)")
    v.add_argument("--isolate-all", action="store_true", help="check the scenario with every FMU isolated")
    v.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    v.set_defaults(func=cmd_validate)

    i = sub.add_parser("inspect", help="list an FMU's variables and capabilities")
    i.add_argument("fmu", help="path to an .fmu, or builtin:NAME")
    i.add_argument("--fmi-version", default="2.0", choices=["2.0", "3.0"],
                   help="for builtin:NAME, which version (default: 2.0)")
    i.add_argument("--no-validate", action="store_true",
                   help="skip fmpy's validation of the modelDescription (default: validate)")
    i.set_defaults(func=cmd_inspect)

    g = sub.add_parser("graph", help="draw a scenario's system: components, connections, loops, stepping order")
    g.add_argument("scenario", help="scenario file (TOML) or SSP package")
    g.add_argument("-o", "--output", required=True,
                   help="picture to write: .png, .svg or .pdf (drawn with matplotlib) or .dot (Graphviz text)")
    g.set_defaults(func=cmd_graph)

    pl = sub.add_parser("plot", help="plot signals of a result CSV against time")
    pl.add_argument("csv", help="a result CSV of cosim run")
    pl.add_argument("signals", nargs="*",
                    help="column names (exact, such as m.y[0]) or shell patterns such as 'plant.*' (default: all)")
    pl.add_argument("-o", "--output", help="image file, any format matplotlib writes, by its suffix: .png, .svg, "
                                           ".pdf, ... (default: the CSV's name with .png)")
    pl.add_argument("--scenario", help="the scenario that wrote the CSV: its components' units label the axes "
                                       "(default: no units; a CSV holds none)")
    pl.add_argument("--overlay", action="store_true", help="every signal on one axis (default: one panel each)")
    pl.set_defaults(func=cmd_plot)

    b = sub.add_parser("build-fmus", help="build the built-in FMUs from their C sources")
    b.add_argument("--fmi-version", action="append", choices=["2.0", "3.0"], help="default: both (repeatable)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date (default: only what changed)")
    b.set_defaults(func=cmd_build_fmus)

    rep = sub.add_parser("report", help="run the paper's scenarios and write tables and figures")
    rep.add_argument("spec", nargs="?", help="report spec (TOML) (default: the repository's "
                                             "scenarios/paper_report.toml, wherever the command runs)")
    rep.add_argument("-o", "--output", default="report", help="output folder (default: report)")
    rep.add_argument("--quick", action="store_true", help="short runs and a tiny tuning budget: a preview in seconds")
    rep.add_argument("--quiet", action="store_true", help="no progress messages")
    rep.add_argument("--scheduler", help="Dask scheduler address for the tuning and judging sweeps "
                                          "(default: local worker processes)")
    rep.add_argument("--resume", action="store_true",
                     help="keep the tuning journals in the output folder and run only what they lack")
    rep.set_defaults(func=cmd_report)

    sw = sub.add_parser("sweep", help="run a parameter sweep or Monte Carlo study of a scenario")
    sw.add_argument("sweep", help="sweep file (TOML)")
    sw.add_argument("-o", "--output", help="output folder (default: the sweep's output, else results/sweeps/NAME)")
    sw.add_argument("--workers", type=int, help="local worker processes (default: one per CPU); 1: this process")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://host:8786")
    sw.add_argument("--retry-failed", action="store_true", help="run failed cases again (finished ones are skipped)")
    sw.add_argument("--timeout", type=float, metavar="SECONDS",
                    help="wall-clock limit of each run (default: the sweep's timeout, else none); a run past it is "
                         "stopped and recorded as 'timeout'")
    sw.add_argument("--keep-stale", action="store_true",
                    help="keep finished runs whose scenario, configs, FMUs or component sources changed since")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=cmd_sweep)

    es = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package (.ssp) with its FMUs")
    es.add_argument("scenario", help="scenario file (.toml)")
    es.add_argument("-o", "--output", required=True, help="the .ssp file to write")
    es.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", help="override a parameter (repeatable)")
    es.add_argument("--ssv", action="store_true", help="parameter values in .ssv files instead of inline")
    es.add_argument("--python-fmus", action="store_true",
                    help="export the Python components as FMI 2.0 FMUs (PythonFMU) into the package")
    es.set_defaults(func=cmd_export_ssp)

    ef = sub.add_parser("export-fmu", help="export a Python component as an FMI 2.0 co-simulation FMU (PythonFMU)")
    ef.add_argument("component", help="package.module:ClassName (importable from the current folder or the Python "
                    "path), e.g. components.smc:SlidingModeController, or path/to/file.py:ClassName")
    ef.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    ef.add_argument("--set", action="append", metavar="PARAM=VALUE", help="start value of a parameter (repeatable)")
    ef.set_defaults(func=cmd_export_fmu)

    for command in sub.choices.values():       # `cosim run X --debug` as well as `cosim --debug run X`
        if "--debug" not in command._option_string_actions:
            command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "fmi_version", None) is None and args.command == "build-fmus":
        args.fmi_version = ["2.0", "3.0"]
    try:
        return args.func(args)
    except ConfigError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CosimError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILURE if isinstance(exc, ComponentError) else EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:   # the reader of our output went away (`cosim inspect X | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:
        if args.debug:
            traceback.print_exc()
        print(f"error: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback; "
              "please report it)", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
