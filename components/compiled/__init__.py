"""Compiled variants of the Python components (numba): the same equations and numbers as the plain classes in
components/, with a step that runs as machine code and can be called from C (cosim.core.native.NativeStep)."""
