"""Compiled and plain variants chosen by the scenario ([experiment] compiled_components, a component's compiled),
forced by the caller (load(..., compiled=), --compiled-components), checked like every key, shown by cosim run."""
from __future__ import annotations

import textwrap

import pytest

from cosim.cli import main
from cosim.core.errors import ConfigError
from cosim.formats.load import load_scenario
from paths import ROOT

COMPONENTS = (ROOT / "components").as_posix()


def _scenario(tmp_path, experiment: str = "", controller: str = "", extra: str = ""):
    """A reference driving an SMC (no FMU: fast to load), with the given extra keys."""
    text = textwrap.dedent(f"""
        connections = ["reference.F_d -> controller.F_d"]
        [experiment]
        stop = 0.01
        step = 0.001
        {experiment}
        [components.reference]
        config = "{COMPONENTS}/reference.toml"
        [components.controller]
        config = "{COMPONENTS}/smc.toml"
        {controller}
        {extra}
    """)
    path = tmp_path / "loop.toml"
    path.write_text(text)
    return path


def _classes(path, **kw) -> dict[str, str]:
    return {n: s.cls for n, s in load_scenario(path, **kw).components.items()}


PLAIN = {"reference": "components.reference:SineReference", "controller": "components.smc:SlidingModeController"}
FAST = {"reference": "components.compiled.reference:SineReferenceCompiled",
        "controller": "components.compiled.smc:SlidingModeControllerCompiled"}


def test_the_experiment_key_picks_every_compiled_variant_and_a_component_key_wins(tmp_path):
    assert _classes(_scenario(tmp_path)) == PLAIN                       # nothing said: the classes as written
    assert _classes(_scenario(tmp_path, "compiled_components = true")) == FAST
    assert _classes(_scenario(tmp_path, "compiled_components = true", "compiled = false")) == {
        **FAST, "controller": PLAIN["controller"]}
    assert _classes(_scenario(tmp_path, "", "compiled = true")) == {**PLAIN, "controller": FAST["controller"]}


def test_false_picks_the_plain_class_of_a_compiled_one_named_directly(tmp_path):
    path = _scenario(tmp_path, "compiled_components = false", f'config = "{COMPONENTS}/smc_compiled.toml"')
    text = path.read_text().replace(f'config = "{COMPONENTS}/smc.toml"\n', "")
    path.write_text(text)
    assert _classes(path) == PLAIN
    path.write_text(text.replace("compiled_components = false", ""))
    assert _classes(path) == {**PLAIN, "controller": FAST["controller"]}


def test_the_caller_forces_a_variant_over_the_file(tmp_path):
    path = _scenario(tmp_path, "compiled_components = true", "compiled = true")
    assert _classes(path, compiled=False) == PLAIN
    assert _classes(_scenario(tmp_path, "compiled_components = false"), compiled=True) == FAST


def test_a_subclass_does_not_inherit_its_parents_compiled_variant(tmp_path):
    """Mine changes the SMC: its parent's compiled twin would silently run other equations."""
    (tmp_path / "mine.py").write_text("from components.smc import SlidingModeController\n\n\n"
                                      "class Mine(SlidingModeController):\n    pass\n")
    path = _scenario(tmp_path, "compiled_components = true", 'class = "mine.py:Mine"')
    assert _classes(path)["controller"] == "mine.py:Mine"
    assert _classes(path, compiled=True)["controller"] == "mine.py:Mine"
    path.write_text(path.read_text().replace('class = "mine.py:Mine"', 'class = "mine.py:Mine"\ncompiled = true'))
    with pytest.raises(ConfigError, match=r"\[components.controller\]: compiled = true, but class 'mine.py:Mine' "
                                          "has no compiled variant"):
        load_scenario(path)


@pytest.mark.parametrize("experiment, controller, extra, message", [
    ('compiled_components = "yes"', "", "", r"\[experiment\] compiled_components must be true or false, not 'yes'"),
    ("compiled_component = true", "", "", r"unknown key 'compiled_component' \(did you mean 'compiled_components'"),
    ("", "compiled = 1", "", r"\[components.controller\]: compiled must be true or false, not 1"),
    ("", "", '[components.plant]\nfmu = "builtin:shank"\ncompiled = true',
     r"\[components.plant\]: compiled chooses the variant of a Python component"),
])
def test_a_wrong_key_or_kind_is_a_clear_error(tmp_path, experiment, controller, extra, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario(_scenario(tmp_path, experiment, controller, extra))


def test_cosim_run_says_which_variant_each_component_runs(tmp_path, capsys):
    path = _scenario(tmp_path, "compiled_components = true", "compiled = false")
    assert main(["run", str(path), "-o", str(tmp_path / "out.csv"), "--quiet"]) == 0
    assert "  components: reference compiled, controller Python (compiled variant available)\n" in capsys.readouterr().out
    assert main(["run", str(path), "-o", str(tmp_path / "out.csv"), "--quiet", "--compiled-components"]) == 0
    assert "  components: reference compiled, controller compiled\n" in capsys.readouterr().out
