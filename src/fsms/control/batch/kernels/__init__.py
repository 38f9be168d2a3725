"""The batch engines' compiled code: building blocks (:mod:`.blocks`, :mod:`.common`) and
kernel templates (:mod:`.nonlinear`, :mod:`.linear`), all real modules.

A template is a module with one *interface section*: an import of the names that depend on
the model structure (sizes, work-array layout, model functions, unrolled steps) from
:mod:`.stand_in`, between two marker lines.  :func:`instantiate` makes the source of a
generated module from it: the template's text with that section replaced by the
structure's definitions, which a generator function writes
(:func:`fsms.control.batch.nonlinear.interface_source`,
:func:`fsms.control.batch.linear.interface_source`).  Every other line of the template is
used as it is.
"""

from __future__ import annotations

import ast
from importlib import resources

__all__ = ["instantiate"]

BEGIN = "# ---- interface:"
END = "# ---- end of interface"


def _section(text: str, name: str) -> tuple[int, int]:
    """Line indices (begin marker, end marker) of the interface section of a template."""
    lines = text.split("\n")
    begin = [i for i, ln in enumerate(lines) if ln.startswith(BEGIN)]
    end = [i for i, ln in enumerate(lines) if ln.startswith(END)]
    if len(begin) != 1 or len(end) != 1 or end[0] < begin[0]:
        raise ValueError(f"kernel template {name} needs one interface section")
    return begin[0], end[0]


def interface_names(template: str) -> set[str]:
    """The names the interface section of ``template`` (a module of this package) imports."""
    text = resources.files(__package__).joinpath(f"{template}.py").read_text("utf-8")
    b, e = _section(text, template)
    tree = ast.parse("\n".join(text.split("\n")[b + 1:e]))
    return {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
            for a in node.names}


def instantiate(template: str, interface: str, title: str) -> str:
    """Source of a generated kernel module: template ``template`` (``'nonlinear'``,
    ``'linear'``) with its interface section replaced by ``interface``, which must define
    every name the section imports.  ``title`` heads the module (what it was made for)."""
    text = resources.files(__package__).joinpath(f"{template}.py").read_text("utf-8")
    b, e = _section(text, template)
    defined = set()
    for node in ast.parse(interface).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, ast.Assign):
            defined.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            defined.update((a.asname or a.name).split(".")[0] for a in node.names)
    missing = interface_names(template) - defined
    if missing:
        raise ValueError(f"the interface for kernel template {template} lacks "
                         f"{', '.join(sorted(missing))}")
    lines = text.split("\n")
    head = [f"# {title}: fsms/control/batch/kernels/{template}.py with the interface "
            "below; do not edit"]
    return "\n".join(head + lines[:b] + [interface.rstrip("\n")] + lines[e + 1:])
