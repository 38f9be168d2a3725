"""The one loader of generated modules (fsms.jit.modules): hashing, checked loads, damaged
files rebuilt, concurrent builders, unwritable cache folders, the compile notice."""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fsms.jit import backend, modules

ROOT = Path(__file__).resolve().parent.parent

_SOURCE = """
import numpy as np

from fsms.jit.backend import njit

TOKEN = {token!r}


@njit
def poly(x):
    # Horner form of 1 + 2 x + 3 x^2
    return 1.0 + x * (2.0 + 3.0 * x)


@njit(signature="float64(float64[::1])")
def total(a):
    s = 0.0
    for v in a:
        s += v
    return s
"""


def _source(token: str) -> str:
    return _SOURCE.format(token=token)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FSMS_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("FSMS_QUIET", "1")
    return tmp_path / "cache" / "jit"


def _file_of(mod) -> Path:
    return Path(mod.__file__)


def test_file_is_named_by_kind_and_hash_and_checked(cache):
    src = _source("named")
    mod = modules.load_generated("test", src)
    path = _file_of(mod)
    assert path.parent == cache
    assert path.name == f"test_{modules.module_hash(src)[:16]}.py"
    text = path.read_text()
    assert text.endswith(src) and text.startswith("# fsms generated module: kind=test ")
    assert modules._valid(text) and not modules._valid(text[:-10])
    assert mod.poly(2.0) == 17.0 and mod.total(__import__("numpy").ones(4)) == 4.0
    assert modules.load_generated("test", src) is mod  # once per process
    assert not list(cache.glob(".*.tmp"))  # no temporary file left behind


def _edited(key, tag):
    """The per-process record of a library file as if its text had changed."""
    digest, deps = modules._LIB_DIGESTS[key]
    return hashlib.sha256(digest + tag).digest(), deps


def test_hash_follows_the_library_modules_imported(monkeypatch):
    """The hash covers fsms modules the source imports, transitively (numba's cache only
    checks the file a function is defined in)."""
    src = "from fsms.jit import backend\n"
    h0 = modules.module_hash(src)
    origin = str(Path(backend.__file__).resolve())
    key = next(k for k in modules._LIB_DIGESTS if str(Path(k).resolve()) == origin)
    monkeypatch.setitem(modules._LIB_DIGESTS, key, _edited(key, b"# edit"))
    assert modules.module_hash(src) != h0
    # relative imports inside fsms are followed too: fsms.simulate._signals imports
    # fsms.jit.backend with "from ..jit.backend import njit"
    sig = modules.module_hash("from fsms.simulate._signals import eval_channels\n")
    monkeypatch.setitem(modules._LIB_DIGESTS, key, _edited(key, b"# again"))
    assert modules.module_hash("from fsms.simulate._signals import eval_channels\n") != sig


def test_hash_changes_with_the_source_and_options(monkeypatch):
    a = modules.module_hash(_source("a"))
    assert a != modules.module_hash(_source("b"))
    monkeypatch.setattr(backend, "OPTIONS_TAG", backend.OPTIONS_TAG + " other")
    assert a != modules.module_hash(_source("a"))


_CHILD = r"""
import json, sys
import numpy as np
from fsms.jit.modules import load_generated
src = sys.stdin.read()
mod = load_generated("test", src)
print(json.dumps({"token": mod.TOKEN, "poly": mod.poly(0.5), "total": mod.total(np.arange(5.0)),
                  "file": mod.__file__}))
"""


def _child(env):
    """A process that loads ``src`` (sent on its stdin) and reports what it computed."""
    return subprocess.Popen([sys.executable, "-c", _CHILD], env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _env(tmp_path, **extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["FSMS_CACHE_DIR"] = str(tmp_path / "cache")
    env["FSMS_QUIET"] = "1"
    env.update(extra)
    return env


def _results(procs, src):
    out = []
    for p in procs:
        stdout, stderr = p.communicate(src, timeout=600)
        assert p.returncode == 0, stderr[-2000:]
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def test_two_processes_building_the_same_new_module(tmp_path):
    src = _source(f"concurrent {os.getpid()}")
    env = _env(tmp_path)
    procs = [_child(env) for _ in range(2)]  # started together: both find no file
    res = _results(procs, src)
    for r in res:
        assert r == {**res[0]} and r["poly"] == 2.75 and r["total"] == 10.0
    path = Path(res[0]["file"])
    assert modules._valid(path.read_text()) and path.read_text().endswith(src)
    assert not list(path.parent.glob(".*.tmp"))
    # and a third process reuses the file as it is
    mtime = path.stat().st_mtime_ns
    assert _results([_child(env)], src)[0] == res[0]
    assert path.stat().st_mtime_ns == mtime


@pytest.mark.parametrize("damage", ["truncated", "emptied", "edited", "no header"])
def test_a_damaged_cached_file_is_rebuilt_not_imported(tmp_path, damage):
    """The checks are on the file's text, before anything is compiled: the children run
    with the pure-Python back end (no numba import and compile per child); an edited file
    that were imported would still give a wrong ``poly``."""
    src = _source(f"damaged {damage}")
    env = _env(tmp_path, FSMS_JIT="0")
    first = _results([_child(env)], src)[0]
    path = Path(first["file"])
    text = path.read_text()
    bad = {"truncated": text[: len(text) // 2],
           "emptied": "",
           # valid Python that would give a wrong result if it were imported
           "edited": text.replace("return 1.0 + x", "return 100.0 + x"),
           "no header": text.split("\n", 1)[1]}[damage]
    path.write_text(bad)
    again = _results([_child(env)], src)[0]
    assert again["poly"] == 2.75 and again["token"] == first["token"]
    assert path.read_text() == text  # rebuilt


def test_unwritable_cache_uses_a_private_folder_or_memory(tmp_path, monkeypatch):
    """A cache path that cannot be created: the private fallback (0700, our uid), never a
    shared folder; and when that is refused too, the module runs from memory."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("FSMS_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setenv("FSMS_QUIET", "1")
    runtime = tmp_path / "runtime"
    runtime.mkdir()
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    mod = modules.load_generated("test", _source("private"))
    path = _file_of(mod)
    assert path.parent == runtime / f"fsms-jit-{os.getuid()}"
    st = os.stat(path.parent)
    assert st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) == 0o700
    assert mod.poly(1.0) == 6.0


def test_a_fallback_folder_open_to_others_is_refused(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("FSMS_CACHE_DIR", str(blocker / "cache"))
    runtime = tmp_path / "runtime"
    shared = runtime / f"fsms-jit-{os.getuid()}"
    shared.mkdir(parents=True)
    os.chmod(shared, 0o777)  # as if someone had prepared it for us
    planted = shared / "anything.py"
    planted.write_text("raise SystemExit('imported a planted file')\n")
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    assert modules.jit_dir() is None
    assert "not a private folder" in capsys.readouterr().err
    mod = modules.load_generated("test", _source("memory"))
    assert mod.__file__.startswith("<fsms generated")
    assert mod.poly(1.0) == 6.0 and mod.total(__import__("numpy").ones(3)) == 3.0
    assert sorted(p.name for p in shared.iterdir()) == ["anything.py"]  # nothing written


def test_a_symlinked_fallback_folder_is_refused(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("FSMS_CACHE_DIR", str(blocker / "cache"))
    runtime = tmp_path / "runtime"
    runtime.mkdir()
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    (runtime / f"fsms-jit-{os.getuid()}").symlink_to(target)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    assert modules.jit_dir() is None


def test_kind_must_be_a_name(cache):
    with pytest.raises(ValueError, match="identifier"):
        modules.load_generated("../x", "X = 1\n")


_NOTICE = r"""
import sys
from fsms.jit import modules
modules.NOTICE_DELAY_S = 0.0  # this tiny module compiles faster than the default delay
mod = modules.load_generated("test", sys.stdin.read(), label="unit structure")
print(mod.poly(1.0))
"""


@pytest.mark.skipif(not backend.available(), reason="the notice is about numba compiles")
def test_compile_notice_once_and_quiet_when_cached(tmp_path):
    src = _source("notice")
    env = _env(tmp_path)
    env.pop("FSMS_QUIET")

    def run(**extra):
        return subprocess.run([sys.executable, "-c", _NOTICE], input=src, text=True,
                              capture_output=True, env={**env, **extra}, timeout=300)

    first = run()
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == "6.0"  # stdout stays clean (the CLI's --json)
    lines = [ln for ln in first.stderr.splitlines() if ln.startswith("fsms:")]
    assert lines[0].startswith("fsms: compiling kernels for unit structure (once, ~")
    assert lines[-1].startswith("fsms: kernels for unit structure done in")
    second = run()
    assert second.returncode == 0 and "compiling" not in second.stderr
    quiet = subprocess.run([sys.executable, "-c", _NOTICE], input=_source("quiet"),
                           text=True, capture_output=True, env={**env, "FSMS_QUIET": "1"},
                           timeout=300)
    assert quiet.returncode == 0 and quiet.stderr.strip() == ""


def test_no_numba_runs_the_same_module_as_python(tmp_path):
    code = textwrap.dedent("""
        import sys
        sys.modules['numba'] = None
        import numpy as np
        from fsms.jit import backend
        from fsms.jit.modules import load_generated
        mod = load_generated("test", sys.stdin.read())
        assert backend.backend() == "python"
        print(mod.poly(0.5), mod.total(np.arange(5.0)))
    """)
    out = subprocess.run([sys.executable, "-c", code], input=_source("python"), text=True,
                         capture_output=True, env=_env(tmp_path), timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["2.75", "10.0"]


@pytest.mark.skipif(not backend.available(), reason="the notice is about numba compiles")
def test_cli_announces_the_first_compile_and_keeps_json_on_stdout(tmp_path):
    """A cold `fsms simulate --json`: the notice on stderr, stdout one JSON document."""
    env = _env(tmp_path)
    env.pop("FSMS_QUIET")
    out = subprocess.run([sys.executable, "-m", "fsms.cli", "simulate", "-p", "paper-eq17",
                          "-T", "0.2", "--out", str(tmp_path / "r.csv"), "--json"],
                         env=env, capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["backend"].startswith("numba")
    assert "fsms: compiling kernels for lumped 1-link 1-mode (once, ~" in out.stderr
