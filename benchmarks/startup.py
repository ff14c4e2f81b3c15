"""Start-up time of the `cosim` command: what a user waits for before anything is simulated.

    python benchmarks/startup.py [--repeat 7] [--no-bytecode-cache]

Each command runs in a fresh subprocess (`python -m cosim.cli ...`, the interpreter running this script), timed
by the wall clock (and the CPU time it used, steadier on a loaded machine), best of --repeat, after one untimed run
(which also builds the plant FMUs if they are not cached); `python -c pass` in the same run is the baseline of the
ratios. The one-step run is a scenario of one Python
component written to a temporary folder; the validation is of scenarios/paper_smc_2hz.toml. The commands run with
bytecode caches, as an installed package has them: written to a temporary PYTHONPYCACHEPREFIX (so the source tree
stays clean) even where PYTHONDONTWRITEBYTECODE is set. --no-bytecode-cache runs them with PYTHONDONTWRITEBYTECODE
and the caches that exist, as on this repository's test machines: the installed libraries have theirs, an editable
install's own modules, never cached, are compiled from source on every run.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COMPONENT = '''
from cosim import PythonComponent


class Constant(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("y", "output", 1.0)

    def do_step(self, t, h):
        pass
'''

ONE_STEP = '''
[experiment]
stop = 0.01
step = 0.01

[components.src]
class = "{component}:Constant"

[output]
csv = "{csv}"
'''


def best_times(argv: list[str], repeat: int, cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """The shortest wall time and the shortest CPU time (user + system) of `repeat` runs of argv, each in a new
    process; a failing run is an error."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
        elapsed = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} failed ({p.returncode}):\n{p.stderr}")
        wall = min(wall, elapsed)
        cpu = min(cpu, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs per command; the best is shown (default: 7)")
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="write no bytecode cache (PYTHONDONTWRITEBYTECODE): uncached modules compile on every run")
    args = ap.parse_args()
    cosim = [sys.executable, "-m", "cosim.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "constant.py").write_text(COMPONENT)
        (tmp / "one_step.toml").write_text(ONE_STEP.format(component=tmp / "constant.py", csv=tmp / "out.csv"))
        cases = [
            ("python -c pass (baseline)", [sys.executable, "-c", "pass"]),
            ("cosim --version", cosim + ["--version"]),
            ("cosim --help", cosim + ["--help"]),
            ("cosim run (one step)", cosim + ["run", str(tmp / "one_step.toml"), "--quiet"]),
            ("cosim validate paper_smc_2hz.toml", cosim + ["validate", str(ROOT / "scenarios" / "paper_smc_2hz.toml")]),
            ("  ... --no-compiled-components", cosim + ["validate", str(ROOT / "scenarios" / "paper_smc_2hz.toml"),
                                                     "--no-compiled-components"]),
        ]
        if args.no_bytecode_cache:
            env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
        else:
            env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
            env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
        for _, argv in cases:
            best_times(argv, 1, tmp, env)
        times = [(label, *best_times(argv, args.repeat, tmp, env)) for label, argv in cases]
    base = times[0][1]
    cache = "no bytecode cache" if args.no_bytecode_cache else "bytecode cached"
    print(f"start-up, best of {args.repeat}, {cache} ({sys.executable}); CPU = user + system of the process")
    print(f"{'command':<36} {'wall [s]':>9} {'x baseline':>11} {'CPU [s]':>8}")
    for label, wall, cpu in times:
        print(f"{label:<36} {wall:>9.3f} {wall / base:>11.1f} {cpu:>8.3f}")


if __name__ == "__main__":
    main()
