"""What a kernel template needs to be a real module as well as part of a generated one.

A kernel template (``fsms/simulate/_kernels.py``) is compiled per model structure: numba
freezes module globals into the machine code, so the structure's sizes and model
functions must be globals of the module the kernels are defined in, and numba caches by
file, so that module is a file per structure.  :mod:`fsms.jit.modules` therefore loads the
generated part of a structure (sizes, model functions from :mod:`fsms.model.codegen`)
followed by the template's text, unchanged.  The template takes those names with
:func:`provided`; imported on its own (lint, tests, documentation) it gets placeholders.
"""

from .backend import njit

__all__ = ["no_model", "provided"]


@njit(signature="int64(float64[::1], float64[::1])")
def no_model(cf, wk):
    """Placeholder model function of a template imported on its own."""
    raise RuntimeError("kernel template imported on its own: it has no model functions")


def provided(namespace: dict, defaults: dict) -> tuple:
    """The values of ``defaults``' names in ``namespace`` (the generated part before the
    template), or the placeholder defaults when the template is imported on its own."""
    return tuple(namespace.get(name, default) for name, default in defaults.items())
