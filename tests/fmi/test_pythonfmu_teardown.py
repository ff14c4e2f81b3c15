"""A process that loaded a PythonFMU FMU exits without touching freed memory (cosim/fmi/pythonfmu_teardown.py).

PythonFMU's export library resets its static interpreter state from a destructor function after the C++
static destructors have freed it; the write into freed memory aborted about one `cosim run` in 30 at exit.
valgrind sees that write in every such process, so the test runs a child that instantiates and frees a
PythonFMU slave under valgrind: once with the release of cosim/fmi/cosimulation.py switched off (the fault
must show, else this PythonFMU no longer has it and the test says so), once as the engine does it (clean).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from paths import TESTS

pytest.importorskip("pythonfmu")
pytestmark = pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")

CHILD = '''
import sys
import cosim.fmi.cosimulation as cosimulation
import cosim.fmi.pythonfmu_teardown as teardown
if sys.argv[2] == "without":
    teardown.release_python_state = lambda dll: None
c = cosimulation.FMUComponent("py", sys.argv[1], validate=False)
c.instantiate()
c.free()
'''


@pytest.fixture(scope="module")
def slave(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("teardown")
    return Path(FmuBuilder.build_FMU(TESTS / "pythonfmu_slaves" / "typed_slave.py", dest=out))


def _exit_faults(slave: Path, release: str, tmp_path: Path) -> list[str]:
    """valgrind's reports of reads and writes of freed memory in the library's exit handler."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, PYTHONMALLOC="malloc")
    p = subprocess.run(["valgrind", "--error-limit=no", sys.executable, str(script), str(slave), release],
                       capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    reports = re.findall(r"^==\d+== (Invalid .*\n(?:==\d+==  .*\n)+)", p.stderr, flags=re.MULTILINE)
    return [r for r in reports if "finalizePythonInterpreter" in r]


def test_freeing_a_pythonfmu_instance_releases_its_state_before_exit(slave, tmp_path):
    if not _exit_faults(slave, "without", tmp_path):
        pytest.skip("this PythonFMU's exit handler does not touch freed memory: the release is not needed")
    assert _exit_faults(slave, "with", tmp_path) == []
