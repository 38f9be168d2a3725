"""``fsms demo | paper``: the paper's model at a glance, and the paper reproduced end to end."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .options import Json, Out, UserError, check_out, emit_json, with_help

__all__ = ["demo_cmd", "paper_cmd"]


def demo_cmd(out: with_help(Out, "Where to write the mode-shape plot (PNG; default "
                                 "fsms-demo.png).") = None,
             as_json: Json = False) -> None:
    """Derive the paper's model, print its equations and modes, and plot mode shapes."""
    check_out(out=out)
    from ..report.demo import run_demo  # lazy: keeps fsms --help free of SymPy/SciPy

    data = run_demo(out if out is not None else Path("fsms-demo.png"), quiet=as_json)
    if as_json:
        emit_json(data)


def paper_cmd(out: with_help(Out, "Directory for report.html, the PNG figures and "
                                  "summary.json (created if needed; default "
                                  "fsms-paper).") = None,
              sections: Annotated[str | None, typer.Option(
                  "--sections", help="Run only these report sections, comma-separated: "
                  "equations, simulation, transfer, identification, decay, closed-loop "
                  "decays, convergence (default: all). The paper numbers of the others are "
                  "listed as not run.")] = None,
              as_json: Json = False) -> None:
    """Reproduce the paper end to end: DIR/report.html (self-contained), figures, summary.json.

    With --json, summary.json goes to stdout instead of the progress bar.
    """
    from ..report.paper import SECTIONS, paper_report  # lazy: fsms --help stays SymPy-free

    chosen = None
    if sections is not None:
        chosen = tuple(x.strip() for x in sections.split(",") if x.strip())
        keys = [k for k, _ in SECTIONS]
        bad = [x for x in chosen if x not in keys]
        if bad or not chosen:
            raise UserError(f"--sections: unknown section(s) {', '.join(bad) or '(none given)'}"
                            f"; expected some of {', '.join(keys)}")
    out = out if out is not None else Path("fsms-paper")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out: cannot create {out}: {exc}") from None
    if as_json:
        emit_json(paper_report(out, sections=chosen))
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description:<60}"), BarColumn(), TextColumn(
            "{task.completed}/{task.total}"), TimeElapsedColumn(), transient=False) as bar:
        task = bar.add_task("fsms paper", total=1)

        def progress(what: str, done: int, total: int) -> None:
            bar.update(task, description=what[:60], completed=done, total=total)

        summary = paper_report(out, progress=progress, sections=chosen)
    rows = summary["paper_vs_fsms"]
    n_done = sum(r["status"] == "computed" for r in rows)
    typer.echo(f"wrote {out / 'report.html'}, {out / 'summary.json'} and "
               f"{sum(len(s['figures']) for s in summary['sections']['done'].values())} figures "
               f"in {summary['timing_s']['total']:.1f} s; {n_done}/{len(rows)} paper numbers "
               "computed")
    if summary["sections_not_run"]:
        typer.echo(f"  sections not run (--sections): {', '.join(summary['sections_not_run'])}")
    for key, why in summary["sections"]["pending"].items():
        typer.echo(f"  not yet in the report: {key} ({why.split(' -> ')[0][:70]}...)")
