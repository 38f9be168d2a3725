"""The documentation site builds with ``mkdocs build --strict`` (every warning is an error:
broken links and anchors, pages missing from the nav, docstrings mkdocstrings cannot parse)."""

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None
    or importlib.util.find_spec("mkdocstrings_handlers") is None,
    reason="mkdocs / mkdocstrings[python] not installed (pip install '.[test]')")


def test_docs_build_strict(tmp_path):
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                          "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir",
                          str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    for page in ("index.html", "tutorial/index.html", "api/index.html",
                 "howto/identify-csv/index.html"):
        assert (tmp_path / "site" / page).is_file(), page
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("fsms.params.load_params", "fsms.model.compile.build_model",
                 "fsms.lti.transfer.transfer_function", "fsms.lti.statespace.plant"):
        assert f'id="{name}"' in api, f"{name} missing from the API reference"
    assert "WARNING" not in res.stderr



# ------------------------------------------------------------ the pages' code runs as printed

_FENCE = re.compile(r"(?P<skip><!-- test: skip[^>]*-->\s*\n)?"
                    r"```(?P<lang>sh|python)\n(?P<code>.*?)```"
                    r"|<!-- test: run\n(?P<hidden>.*?)-->", re.S)
# pages whose code is run, in order, in one working directory (later pages use its files)
PAGES = ("tutorial.md", "howto/python-control.md", "howto/identify-csv.md")


def blocks(page: str) -> list[tuple[str, str]]:
    """(language, code) of every runnable block: ```sh / ```python fences not preceded by
    ``<!-- test: skip ... -->``, and hidden ``<!-- test: run ... -->`` shell steps (the edits a
    reader makes by hand)."""
    text = (ROOT / "docs" / page).read_text()
    out = []
    for m in _FENCE.finditer(text):
        if m.group("hidden") is not None:
            out.append(("sh", m.group("hidden")))
        elif not m.group("skip"):
            out.append((m.group("lang"), m.group("code")))
    return out


def test_pages_have_code():
    for page in PAGES:
        assert blocks(page), page


# Runs one page's blocks in order in one process: Python blocks share a namespace (they build
# on each other, as in a reader's session), shell blocks run in bash; stops at the first error.
_DRIVER = r"""
import json, subprocess, sys, traceback
ns = {"__name__": "__main__"}
for i, (lang, code) in enumerate(json.load(sys.stdin)):
    if lang == "python":
        try:
            exec(compile(code, f"<block {i}>", "exec"), ns)
        except Exception:
            traceback.print_exc()
            sys.exit(f"python block {i} failed:\n{code}")
    else:
        res = subprocess.run(["bash", "-euo", "pipefail", "-c", code], capture_output=True,
                             text=True)
        if res.returncode:
            sys.exit(f"shell block {i} failed:\n{code}\n{res.stdout}\n{res.stderr}")
"""


@pytest.mark.parametrize("pages", [PAGES], ids=["tutorial+howtos"])
def test_pages_code_runs(tmp_path, pages):
    """Following the tutorial and the how-tos as printed works (acceptance: a new user)."""
    env = dict(os.environ, MPLBACKEND="Agg")
    for page in pages:
        res = subprocess.run([sys.executable, "-c", _DRIVER], input=json.dumps(blocks(page)),
                             cwd=tmp_path, env=env, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, f"docs/{page}: {res.stderr[-4000:]}"
