"""Every fenced code block of README.md and docs/*.md runs as written from a fresh clone.

The tracked files (`git ls-files`) are copied to a temporary folder, one copy per document, and the blocks of a
document run there in order (a block may use what an earlier block of the same document wrote):
- ```bash / ```sh / ```console: bash with `set -e`, this venv's `cosim` and `python` first on PATH (in a console
  block only the lines after a `$ ` prompt; the others are output);
- ```python: this venv's python, from the clone's root;
- ```toml: must parse; a block with both `[experiment]` and `[components...]` is a whole scenario and is written to
  `scenarios/` (its paths are relative to a scenario file) and must pass `cosim validate`; a block naming a base
  `scenario` is a sweep file, written there too, whose runs must plan against that scenario (every check `cosim
  sweep` makes before running); the component tables of a block without `[experiment]` must read as a scenario's
  (known keys and types, existing configs);
- ```text and ``` without a language are listings and are not run.
After the README's blocks, nothing untracked and not git-ignored may be left in the clone. Every test file the
documents name (`tests/.../test_x.py`, or `test_x.py` alone) exists.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from paths import ROOT

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = {"bash", "sh", "console", "shell"}
LISTING = {"", "text"}
TIMEOUT = 300.0    # s per block on an idle machine; the slowest (README "Using it", about 20 s of CPU) takes 45-90 s
                   # on a loaded 2-core one, the README's benchmark block longer: block_timeout() scales it with the load


def block_timeout() -> float:
    """TIMEOUT times the machine's load per core (at least 1): a block is not failed for sharing its CPUs."""
    try:
        load = os.getloadavg()[0] / (os.cpu_count() or 1)
    except OSError:
        load = 1.0
    return TIMEOUT * max(1.0, load)

# Blocks known to fail on this branch, by the sha1 of their text, so that an edited block runs again for real.
# docs/sweeps.md belongs to the sweeps work of issue 11 item 1 (its Python example hangs without a
# `__main__` guard): not run here until that text changes.
KNOWN_BROKEN = {
    "0585889df098cf21fb49b9d7fd0ecf6813571a99": "docs/sweeps.md Python API: issue 11 item 1",
}

FENCE = re.compile(r"^(\s*)```\s*([\w+-]*)\s*$")
TEST_FILE = re.compile(r"\b(tests/[\w/]+\.py|test_\w+\.py)\b")

# a sweep block: every check `cosim sweep` makes before its first run; a fragment's component tables as a scenario's
SWEEP_CHECK = ("import sys; from cosim.studies.design import load_sweep; from cosim.studies.planning import plan; "
               "print(len(plan(load_sweep(sys.argv[1])).tasks), 'runs')")
COMPONENTS_CHECK = ("import sys; from pathlib import Path; from cosim.core.tomlfile import read_toml; "
                    "from cosim.formats.toml_scenario import _components; p = Path(sys.argv[1]); "
                    "_components(read_toml(p)['components'], p.parent, str(p))")


@dataclass
class Block:
    doc: Path
    line: int           # 1-based line of the opening fence
    lang: str
    text: str

    @property
    def rel(self) -> str:
        return self.doc.relative_to(ROOT).as_posix()

    @property
    def id(self) -> str:
        return f"{self.rel}:{self.line}:{self.lang or 'plain'}"

    @property
    def sha(self) -> str:
        return hashlib.sha1(self.text.encode()).hexdigest()


def extract_blocks(doc: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, with the indentation of their fence removed."""
    blocks: list[Block] = []
    lines = doc.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = len(m.group(1)), m.group(2).lower(), i + 1
        body = []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        if i == len(lines):
            raise AssertionError(f"{doc}:{start}: unclosed code block")
        blocks.append(Block(doc, start, lang, "\n".join(body) + "\n"))
        i += 1
    return blocks


ALL_BLOCKS = [b for doc in DOCS for b in extract_blocks(doc)]


@dataclass
class Clone:
    """One fresh copy of the tracked files, and which of its document's blocks already ran there."""
    path: Path
    done: set = field(default_factory=set)


def _fresh_clone(dest: Path) -> Path:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for rel in filter(None, files.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():                        # a tracked file deleted in the working tree is not copied
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(git + ["init", "-q"], cwd=dest, check=True)
    subprocess.run(git + ["add", "-A"], cwd=dest, check=True)
    return dest


@pytest.fixture(scope="module")
def clones(tmp_path_factory):
    made: dict[str, Clone] = {}

    def get(doc: str) -> Clone:
        if doc not in made:
            made[doc] = Clone(_fresh_clone(tmp_path_factory.mktemp(doc.replace("/", "_") + "-clone")))
        return made[doc]

    return get


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    env.pop("PYTHONPATH", None)
    return env


def run_block(block: Block, clone: Path) -> None:
    """Run one block in `clone`; raise AssertionError with its output if it fails."""
    where = f"{block.id} (in {clone})"
    if block.lang in SHELL:
        text = block.text if block.lang != "console" else "\n".join(   # console: the "$ " lines; the rest is output
            line[2:] for line in block.text.splitlines() if line.startswith("$ "))
        cmd = ["bash", "-c", "set -e\n" + text]
    elif block.lang == "python":
        script = clone.parent / f"block_{block.line}.py"
        script.write_text(block.text)
        cmd = [sys.executable, str(script)]
    elif block.lang == "toml":
        try:
            data = tomllib.loads(block.text)
        except tomllib.TOMLDecodeError as exc:
            raise AssertionError(f"{where}: not valid TOML: {exc}") from None
        scenario = clone / "scenarios" / f"_doc_block_{block.line}.toml"
        if "experiment" in data and "components" in data:
            cmd = [sys.executable, "-m", "cosim.cli", "validate", str(scenario.relative_to(clone))]
        elif isinstance(data.get("scenario"), str) and "components" not in data:
            cmd = [sys.executable, "-c", SWEEP_CHECK, str(scenario.relative_to(clone))]
        elif "components" in data:
            cmd = [sys.executable, "-c", COMPONENTS_CHECK, str(scenario.relative_to(clone))]
        else:
            return
        scenario.write_text(block.text)
    else:
        raise AssertionError(f"{where}: unknown language {block.lang!r}: use text for a listing")
    timeout = block_timeout()
    try:
        p = subprocess.run(cmd, cwd=clone, env=_env(), capture_output=True, text=True, timeout=timeout,
                           stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{where}: still running after {timeout:.0f} s (load {os.getloadavg()[0]:.1f})") from None
    if block.lang == "toml":
        scenario.unlink()
    if p.returncode != 0:
        raise AssertionError(f"{where}: exit {p.returncode}\n--- stdout\n{p.stdout[-4000:]}\n"
                             f"--- stderr\n{p.stderr[-4000:]}")


def _params():
    for b in ALL_BLOCKS:
        marks = []
        if b.lang in LISTING:
            marks.append(pytest.mark.skip(reason="a listing, not run"))
        elif b.sha in KNOWN_BROKEN:
            marks.append(pytest.mark.xfail(reason=KNOWN_BROKEN[b.sha], run=False))
        yield pytest.param(b, id=b.id, marks=marks)


@pytest.mark.parametrize("block", list(_params()))
def test_block_runs(block: Block, clones) -> None:
    clone = clones(block.rel)
    for earlier in ALL_BLOCKS:            # blocks of the same document before this one, if not run yet (-k ...)
        if earlier.doc == block.doc and earlier.line < block.line and earlier.line not in clone.done \
                and earlier.lang not in LISTING and earlier.sha not in KNOWN_BROKEN:
            clone.done.add(earlier.line)
            try:
                run_block(earlier, clone.path)
            except AssertionError:
                pass                      # reported by its own test
    clone.done.add(block.line)
    run_block(block, clone.path)


def test_readme_leaves_nothing_untracked(clones) -> None:
    """The README's commands write under git-ignored folders only (results/, report/, build/)."""
    clone = clones("README.md")
    for b in extract_blocks(ROOT / "README.md"):
        if b.line not in clone.done and b.lang not in LISTING:
            clone.done.add(b.line)
            run_block(b, clone.path)
    status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=clone.path,
                            capture_output=True, text=True, check=True).stdout
    untracked = [line[3:] for line in status.splitlines() if line.startswith("??")]
    assert not untracked, f"the README's commands leave untracked files: {untracked[:10]}"


def test_extractor_finds_blocks() -> None:
    """The extractor sees the blocks a reader sees (guards against a regex that silently finds nothing)."""
    readme = extract_blocks(ROOT / "README.md")
    langs = [b.lang for b in readme]
    assert "bash" in langs and "python" in langs and "toml" in langs
    assert all(b.text.strip() for b in ALL_BLOCKS)


def test_runner_fails_a_broken_block(tmp_path) -> None:
    """The harness itself: a failing command, bad TOML and an invalid scenario fail; console output is not run."""
    (tmp_path / "scenarios").mkdir()
    doc = ROOT / "README.md"
    run_block(Block(doc, 1, "console", "$ echo hello\nhello\n$ true\n"), tmp_path)
    for block in (Block(doc, 2, "bash", "true\nfalse\ntrue\n"),
                  Block(doc, 3, "toml", "a = [\n"),
                  Block(doc, 4, "toml", '[experiment]\nstop = 1.0\n[components.x]\nfmu = "nowhere.fmu"\n'),
                  Block(doc, 5, "python", "raise SystemExit(3)\n")):
        with pytest.raises(AssertionError):
            run_block(block, tmp_path)


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: d.relative_to(ROOT).as_posix())
def test_the_test_files_named_exist(doc: Path) -> None:
    """The documents name test files as evidence; a moved test must not leave a stale path behind."""
    names = {p.name for p in (ROOT / "tests").rglob("test_*.py")}
    stale = sorted({m for m in TEST_FILE.findall(doc.read_text())
                    if not ((ROOT / m).is_file() if m.startswith("tests/") else m in names)})
    assert not stale, f"{doc.name} names test files that do not exist: {stale}"


EXPORT = re.compile(r"cosim export-ssp (\S+\.toml)([^\n#]*)")


def test_an_export_of_python_components_is_shown_with_python_fmus() -> None:
    """`cosim export-ssp` refuses a scenario with Python components unless --python-fmus is given: a document must
    not show the option as optional ([--python-fmus]) for such a scenario."""
    from cosim.formats.load import load_scenario

    wrong = []
    for doc in DOCS:
        for scenario, options in EXPORT.findall(doc.read_text()):
            python = [s.name for s in load_scenario(ROOT / scenario).components.values() if s.cls is not None]
            if python and "--python-fmus" not in re.sub(r"\[[^\]]*\]", "", options).split():
                wrong.append(f"{doc.name}: cosim export-ssp {scenario}{options} (Python components: {python})")
    assert not wrong, wrong
