"""Every way a run can go wrong, one row each, through the `cosim` CLI as a user runs it.

Each row gives the FMUs to build, the scenario, the expected exit code, the words the message must
contain and the CSV rows that must be on disk. Every row also checks that the message has no
traceback and that no temporary folder is left behind (the test runs with a private temp dir).
"""
from __future__ import annotations

import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pytest

from cosim.cli import main

EXP = "[experiment]\nstop = 1.0\nstep = 0.01\n"
ROWS_BEFORE_FAIL = 50     # fail_time 0.5 s, step 0.01 s: t = 0 .. 0.49 are on disk when step 0.49 -> 0.5 fails


def crasher(mode: int, extra: str = "", fmu: str = "{crasher}") -> str:
    return (EXP + f'[components.c]\nfmu = "{fmu}"\nparameters = {{ mode = {mode}, fail_time = 0.5 }}\n' + extra)


def gains_loop(offset: float) -> str:
    return ('connections = ["g1.y -> g2.u", "g2.y -> g1.u"]\n' + EXP
            + f'[components.g1]\nfmu = "{{gain}}"\nparameters = {{ k = 2.0, offset = {offset} }}\n'
            + '[components.g2]\nfmu = "{gain}"\nparameters = { k = 2.0 }\n')


# broken archives, made from the crasher FMU ---------------------------------------------------------
def _rewrite(src: Path, dst: Path, entry: Callable[[str, bytes], tuple[str, bytes] | None]) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            item = entry(info.filename, zin.read(info))
            if item is not None:
                zout.writestr(item[0], item[1])


def _md(edit: Callable[[bytes], bytes]) -> Callable[[str, bytes], tuple[str, bytes]]:
    return lambda n, d: (n, edit(d) if n == "modelDescription.xml" else d)


def not_a_zip(src: Path, dst: Path) -> None:
    dst.write_text("this is not an FMU")


def truncated(src: Path, dst: Path) -> None:
    dst.write_bytes(src.read_bytes()[: src.stat().st_size // 2])


def no_model_description(src: Path, dst: Path) -> None:
    _rewrite(src, dst, lambda n, d: None if n == "modelDescription.xml" else (n, d))


def malformed_model_description(src: Path, dst: Path) -> None:
    _rewrite(src, dst, _md(lambda d: d.replace(b"</fmiModelDescription>", b"")))


def no_binary_for_this_platform(src: Path, dst: Path) -> None:
    _rewrite(src, dst, lambda n, d: (n.replace("linux64", "win64").replace(".so", ".dll"), d))


def escaping_entry(src: Path, dst: Path) -> None:
    _rewrite(src, dst, lambda n, d: (n, d))
    with zipfile.ZipFile(dst, "a") as zf:
        zf.writestr("../../evil.txt", "escaped")


def wrong_guid(src: Path, dst: Path) -> None:
    _rewrite(src, dst, _md(lambda d: d.replace(b'guid="{', b'guid="{0')))


def wrong_token(src: Path, dst: Path) -> None:
    _rewrite(src, dst, _md(lambda d: d.replace(b'instantiationToken="{', b'instantiationToken="{0')))


@dataclass
class Case:
    id: str
    scenario: str                       # {crasher}, {crasher3}, {gain}, {lag}, {broken} are replaced by paths
    code: int
    words: list[str]
    rows: int | None = None             # CSV rows on disk afterwards (None: no CSV expected)
    broken: Callable[[Path, Path], None] | None = None   # makes {broken} from the FMI 2.0 (or 3.0) crasher
    fmi3: bool = False
    args: list[str] = field(default_factory=list)


CASES = [
    # FMUs that crash or hang, isolated: the master survives and names the component and the time
    Case("segfault", crasher(1, "isolate = true\n"), 1, ["component 'c'", "SIGSEGV", "Segmentation fault", "t = 0.49 s"],
         ROWS_BEFORE_FAIL),
    Case("abort", crasher(2, "isolate = true\n"), 1, ["component 'c'", "SIGABRT", "t = 0.49 s"], ROWS_BEFORE_FAIL),
    Case("exit", crasher(3, "isolate = true\n"), 1, ["component 'c'", "exited with code 3", "t = 0.49 s"],
         ROWS_BEFORE_FAIL),
    Case("hang", crasher(4, "isolate = true\ntimeout = 1.0\n"), 1,
         ["component 'c'", "did not return within 1 s", "timeout", "t = 0.49 s"], ROWS_BEFORE_FAIL),
    Case("segfault-fmi3", crasher(1, "isolate = true\n", "{crasher3}"), 1, ["SIGSEGV", "t = 0.49 s"], ROWS_BEFORE_FAIL),
    Case("isolate-all-flag", crasher(1), 1, ["SIGSEGV", "t = 0.49 s"], ROWS_BEFORE_FAIL, args=["--isolate-all"]),
    Case("isolate-experiment", crasher(2).replace("step = 0.01\n", "step = 0.01\nisolate = true\n"), 1,
         ["SIGABRT"], ROWS_BEFORE_FAIL),
    # FMU status codes and non-finite outputs, in process and isolated
    Case("status-error", crasher(5), 1, ["component 'c'", "fmi2DoStep returned Error", "crasher: error at t = 0.5",
                                         "t = 0.49 s"], ROWS_BEFORE_FAIL),
    Case("status-error-isolated", crasher(5, "isolate = true\n"), 1,
         ["component 'c'", "fmi2DoStep returned Error", "crasher: error at t = 0.5"], ROWS_BEFORE_FAIL),
    Case("status-discard", crasher(6), 1, ["fmi2DoStep returned Discard", "step discarded"], ROWS_BEFORE_FAIL),
    Case("status-fatal", crasher(9), 1, ["fmi2DoStep returned Fatal", "crasher: fatal"], ROWS_BEFORE_FAIL),
    Case("status-error-fmi3", crasher(5, fmu="{crasher3}"), 1, ["fmi3DoStep returned Error"], ROWS_BEFORE_FAIL),
    Case("status-warning", crasher(7), 0, ["logged 51 warnings", "crasher: warning at t = 1"], 101),
    Case("status-warning-isolated", crasher(7, "isolate = true\n"), 0, ["logged 51 warnings"], 101),
    Case("nan-output", crasher(8), 1, ["component 'c'", "non-finite", "y = nan", "t = 0.49 s"], ROWS_BEFORE_FAIL),
    Case("inf-output", crasher(10), 1, ["non-finite", "y = inf"], ROWS_BEFORE_FAIL),
    Case("nan-output-isolated", crasher(8, "isolate = true\n"), 1, ["non-finite", "y = nan"], ROWS_BEFORE_FAIL),
    Case("python-raises", EXP + '[components.bad]\nclass = "pycomps:Faulty"\nparameters = { fail_time = 0.3 }\n', 1,
         ["component 'bad' raised RuntimeError", "the model diverged", "t = 0.3 s"], 31),
    # broken FMU archives: refused before anything runs
    Case("not-a-zip", crasher(0, fmu="{broken}"), 2, ["not an FMU", "not a zip"], broken=not_a_zip),
    Case("truncated-zip", crasher(0, fmu="{broken}"), 2, ["truncated"], broken=truncated),
    Case("no-model-description", crasher(0, fmu="{broken}"), 2, ["no modelDescription.xml"],
         broken=no_model_description),
    Case("malformed-model-description", crasher(0, fmu="{broken}"), 2, ["not well-formed XML", "line", "column"],
         broken=malformed_model_description),
    Case("no-binary-for-platform", crasher(0, fmu="{broken}"), 2,
         ["no binary for this platform", "binaries for: win64"], broken=no_binary_for_this_platform),
    Case("path-escapes-folder", crasher(0, fmu="{broken}"), 2, ["refused", "../../evil.txt", "outside"],
         broken=escaping_entry),
    Case("guid-mismatch", crasher(0, fmu="{broken}"), 2, ["GUID", "does not match this binary"], broken=wrong_guid),
    Case("token-mismatch", crasher(0, fmu="{broken}"), 2, ["instantiation token does not match"],
         broken=wrong_token, fmi3=True),
    Case("missing-fmu", crasher(0, fmu="nowhere.fmu"), 2, ["does not exist", "nowhere.fmu"]),
    # scenario mistakes that need real FMUs
    Case("parameter-below-fmu-min", EXP + '[components.lag]\nfmu = "{lag}"\nparameters = { T = -1.0 }\n', 2,
         ["lag.T = -1.0 is outside its declared range", "1e-09"]),
    Case("unsolvable-algebraic-loop", gains_loop(1.0), 2,
         ["did not converge", "algebraic loop", "g1 -> g2 -> g1"]),
    Case("isolate-not-bool", crasher(0, 'isolate = "yes"\n'), 2, ["isolate must be true or false"]),
    Case("timeout-not-number", crasher(0, 'isolate = true\ntimeout = "10"\n'), 2,
         ["timeout must be a positive number of seconds"]),
    Case("timeout-zero", crasher(0, "isolate = true\ntimeout = 0\n"), 2, ["timeout must be a positive number"]),
    Case("timeout-without-isolate", crasher(0, "timeout = 5\n"), 2, ["timeout only applies to an isolated FMU"]),
    Case("isolate-python-component", EXP + '[components.p]\nclass = "pycomps:Constant"\nisolate = true\n', 2,
         ["Python components"]),
    Case("isolate-misspelt", crasher(0, "isolat = true\n"), 2, ["unknown key 'isolat'", "did you mean 'isolate'"]),
    Case("step-not-number", EXP.replace("step = 0.01", 'step = "0.01"') + '[components.p]\nclass = "pycomps:Constant"\n',
         2, ["step must be a number of seconds"]),
    Case("multiplier-not-int", EXP + '[components.p]\nclass = "pycomps:Constant"\nstep_multiplier = 1.5\n', 2,
         ["step_multiplier must be a whole number"]),
    Case("toml-syntax-line-column", EXP + "[components.p\nclass = 1\n", 2, ["TOML syntax error", "line 4", "column"]),
]


def scenario_text(case: Case, build_test_fmu: Callable[..., Path], tmp_path: Path) -> str:
    """The case's scenario with the paths of the FMUs it names (a broken one made in tmp_path)."""
    paths = {"crasher": build_test_fmu("crasher", "2.0"), "crasher3": build_test_fmu("crasher", "3.0"),
             "gain": build_test_fmu("gain"), "lag": build_test_fmu("first_order_lag")}
    if case.broken is not None:
        paths["broken"] = tmp_path / "broken.fmu"
        case.broken(paths["crasher3" if case.fmi3 else "crasher"], paths["broken"])
    text = case.scenario
    for key, path in paths.items():
        text = text.replace("{" + key + "}", path.as_posix())
    return text


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_failure_is_a_clear_message(case, build_test_fmu, tmp_path, private_tmp, capsys):
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(scenario_text(case, build_test_fmu, tmp_path))
    csv = tmp_path / "out.csv"
    code = main(["run", str(scenario), "-o", str(csv), "--quiet", *case.args])
    captured = capsys.readouterr()
    err = captured.err if case.code else captured.out
    assert code == case.code, err
    assert "Traceback" not in err
    if case.code:
        assert "error: " in err, err
    for word in case.words:
        assert word in err, (word, err)
    if case.rows is None:
        assert not csv.exists()
    else:
        assert len(pd.read_csv(csv)) == case.rows
    assert list(private_tmp.iterdir()) == []


@pytest.mark.parametrize("before", [True, False], ids=["cosim --debug run", "cosim run --debug"])
def test_debug_flag_shows_the_traceback(before, build_test_fmu, tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(crasher(5).replace("{crasher}", build_test_fmu("crasher").as_posix()))
    args = ["run", str(scenario), "-o", str(tmp_path / "out.csv"), "--quiet"]
    assert main(["--debug", *args] if before else [*args, "--debug"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "fmi2DoStep returned Error" in err
