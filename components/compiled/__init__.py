"""Compiled variants of the Python components (numba): the same equations and numbers as the plain classes in
components/, with a step that runs as machine code and that C can call (cosim.core.native.NativeStep).

A scenario picks the compiled variant per component by its class (`class = "components.compiled.smc:
SlidingModeControllerCompiled"`) or through a `*_compiled.toml` config beside the plain one in components/;
`compiled(scenario)` switches every component of a loaded scenario that has a compiled variant.
"""
from __future__ import annotations

import dataclasses

from cosim.formats.scenario import Scenario

VARIANTS = {
    "components.reference:SineReference": "components.compiled.reference:SineReferenceCompiled",
    "components.reference:GaitReference": "components.compiled.reference:GaitReferenceCompiled",
    "components.sensor:ForceSensor": "components.compiled.sensor:ForceSensorCompiled",
    "components.observer:SlidingModeObserver": "components.compiled.observer:SlidingModeObserverCompiled",
    "components.smc:SlidingModeController": "components.compiled.smc:SlidingModeControllerCompiled",
    "components.rbf_smc:RBFSlidingModeController": "components.compiled.rbf_smc:RBFSlidingModeControllerCompiled",
}


def compiled(scenario: Scenario) -> Scenario:
    """A copy of `scenario` in which every component with a compiled variant (VARIANTS) uses it."""
    specs = {name: dataclasses.replace(spec, cls=VARIANTS.get(spec.cls, spec.cls))
             for name, spec in scenario.components.items()}
    return dataclasses.replace(scenario, components=specs)
