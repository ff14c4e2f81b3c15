"""Compiled variants of the Python components (numba): the same equations and numbers as the plain classes in
components/, with a step that runs as machine code and that C can call (cosim.core.native.NativeStep).

A scenario picks the compiled variants without naming them: `[experiment] compiled_components = true` (or a
component's own `compiled = true`), which each plain class's `compiled_variant` resolves
(cosim.formats.variants); a class named directly (`class = "components.compiled.smc:
SlidingModeControllerCompiled"`, or a `*_compiled.toml` config beside the plain one in components/) works too.
`compiled(scenario)` switches every component of a loaded scenario that has a compiled variant.
"""
from __future__ import annotations

import copy
import dataclasses

from components.observer import SlidingModeObserver
from components.rbf_smc import RBFSlidingModeController
from components.reference import GaitReference, SineReference
from components.sensor import ForceSensor
from components.smc import SlidingModeController
from cosim.formats.scenario import Scenario
from cosim.formats.variants import choose_variants

VARIANTS = {f"{c.__module__}:{c.__qualname__}": c.compiled_variant
            for c in (SineReference, GaitReference, ForceSensor, SlidingModeObserver, SlidingModeController,
                      RBFSlidingModeController)}


def compiled(scenario: Scenario) -> Scenario:
    """A copy of `scenario` in which every component with a compiled variant uses it."""
    specs = {name: copy.copy(spec) for name, spec in scenario.components.items()}
    choose_variants(specs, force=True)
    return dataclasses.replace(scenario, components=specs)
