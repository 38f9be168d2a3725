"""The one writer and loader of generated modules (simulation, plant and batch kernels).

A generated module is Python source assembled by fsms for one model structure.  numba can
keep the machine code of a function only when the function lives in a real file, so each
module is written once under ``cache_dir()/jit`` and imported from there:

- **one hashing rule**: sha256 of the source, of the fsms library modules it imports
  (followed transitively, so editing a kernel building block invalidates every module
  compiled against it — numba's own cache only looks at the file a function is defined
  in) and, when it compiles (imports fsms.jit.backend), of the numba version and the
  compile-options tag; the file is ``<kind>_<hash16>.py``;
- **atomic writes**: a temporary file with a unique name (pid + random) in the same folder,
  fsync, then a hard link (first writer wins, the file is never rewritten under a reader or
  a concurrent numba cache writer) or ``os.replace`` over a damaged file;
- **checked loads**: the file's first line carries the sha256 of the rest; a file whose
  body does not match (truncated, emptied, edited) is rebuilt, never imported.  The module
  is executed from the text that was checked, not re-read;
- **no shared temp folder**: when the cache folder is not writable a private folder is used
  (created 0700, refused unless it is a real folder owned by the current user and closed
  to others), else the module is executed from memory without a disk cache.

The first compile of a structure tells the user on stderr (``FSMS_QUIET=1`` silences it):
``fsms: compiling kernels for <structure> (once, ~N s)...`` with the elapsed time.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import json
import linecache
import os
import secrets
import stat
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

from .._paths import cache_dir
from . import backend

__all__ = ["cold_functions", "compile_notice", "jit_dir", "load_generated", "module_hash"]

_HEADER = "# fsms generated module: kind={kind} sha256={body}; do not edit\n"
_LOADED: dict[str, ModuleType] = {}
_LIB_DIGESTS: dict[str, tuple[bytes, list[str]]] = {}  # origin -> (sha256, fsms imports)
_LOCK = threading.Lock()
_REFUSED: set[Path] = set()
_DEFAULT_ESTIMATE_S = 30.0
NOTICE_DELAY_S = 0.5  # a block that loads cached machine code is done before this


# ------------------------------------------------------------------ hashing

def _import_lines(source: str):
    """The import statements of ``source``, at any indentation, a parenthesised one joined
    whole: only these lines are parsed (parsing whole modules was most of the time of
    loading a cached kernel).  A docstring line that looks like an import only makes the
    hash more conservative."""
    lines = source.splitlines()
    i = 0
    while i < len(lines):
        text = lines[i].split("#", 1)[0].strip()  # an import holds no string, so no '#'
        i += 1
        if not (text.startswith("import ") or (text.startswith("from ") and " import" in text)):
            continue
        if "(" in text:
            while ")" not in text and i < len(lines):
                text += " " + lines[i].split("#", 1)[0].strip()
                i += 1
        yield text


def _import_statements(source: str) -> list[ast.stmt]:
    found = []
    for text in _import_lines(source):
        try:
            found.extend(ast.parse(text).body)
        except SyntaxError:  # prose that starts like an import
            continue
    return found


def _imported_fsms_modules(source: str, package: str | None) -> set[str]:
    """Names of the fsms modules a source imports (absolute or relative)."""
    found: set[str] = set()
    for node in _import_statements(source):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "fsms")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if not package:
                    continue
                base = importlib.util.resolve_name("." * node.level + (node.module or ""),
                                                   package)
            else:
                base = node.module or ""
            if base.split(".")[0] != "fsms":
                continue
            found.add(base)
            # ``from fsms.jit import linalg`` imports a module too
            found.update(f"{base}.{a.name}" for a in node.names
                         if _is_submodule(base, a.name))
    return found


def _is_submodule(package: str, name: str) -> bool:
    spec = importlib.util.find_spec(package)
    return bool(spec and spec.submodule_search_locations) and \
        importlib.util.find_spec(f"{package}.{name}") is not None


def _library_digest(name: str, seen: set[str], h) -> None:
    """Feed the source of fsms module ``name`` and of the fsms modules it imports."""
    if name in seen:
        return
    seen.add(name)
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        h.update(f"<{name}: no source>".encode())
        return
    known = _LIB_DIGESTS.get(spec.origin)
    if known is None:  # a library file is read and parsed once per process
        data = Path(spec.origin).read_bytes()
        package = name if spec.submodule_search_locations else name.rpartition(".")[0]
        known = (hashlib.sha256(data).digest(),
                 sorted(_imported_fsms_modules(data.decode("utf-8"), package)))
        _LIB_DIGESTS[spec.origin] = known
    digest, deps = known
    h.update(name.encode() + b"\0" + digest)
    for dep in deps:
        _library_digest(dep, seen, h)


# CPython 3.11's ast.parse is not thread-safe (two threads parsing at once can raise
# SystemError "AST constructor recursion depth mismatch"), and simulations run on threads
# (fsms move-map, Dask workers) hash their kernel's source at every call
_PARSE_LOCK = threading.Lock()


def _hash(source: str) -> tuple[str, bool]:
    """(module hash, whether the module compiles anything: it imports fsms.jit.backend)."""
    lib = hashlib.sha256()
    seen: set[str] = set()
    with _PARSE_LOCK:
        for dep in sorted(_imported_fsms_modules(source, None)):
            _library_digest(dep, seen, lib)
    h = hashlib.sha256(source.encode("utf-8"))
    h.update(b"\0" + lib.digest())
    compiles = "fsms.jit.backend" in seen
    if compiles:
        h.update(b"\0" + backend.backend().encode() + b"\0" + backend.OPTIONS_TAG.encode())
    return h.hexdigest(), compiles


def module_hash(source: str) -> str:
    """sha256 (hex) of ``source`` and of the fsms modules it imports, and, for a module that
    compiles (it imports fsms.jit), of the numba version and the compile options."""
    return _hash(source)[0]


def _file_text(kind: str, source: str) -> str:
    body = hashlib.sha256(source.encode("utf-8")).hexdigest()
    return _HEADER.format(kind=kind, body=body) + source


def _valid(text: str) -> bool:
    """True if the header's sha256 matches the body (the first line is the header)."""
    head, sep, body = text.partition("\n")
    prefix = "# fsms generated module: kind="
    if not sep or not head.startswith(prefix) or " sha256=" not in head:
        return False
    digest = head.split(" sha256=", 1)[1].split(";", 1)[0]
    return digest == hashlib.sha256(body.encode("utf-8")).hexdigest()


# ------------------------------------------------------------------ where files go

def _usable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return path.is_dir() and os.access(path, os.W_OK | os.X_OK)


def _private_dir() -> Path | None:
    """A folder only the current user can write, or None (then: no disk cache)."""
    if not hasattr(os, "getuid"):
        return None
    uid = os.getuid()
    base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    path = Path(base) / f"fsms-jit-{uid}"
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError:
        return None
    try:
        st = os.lstat(path)
    except OSError:
        return None
    # someone else's folder, a symlink, or one others can write: never import from it
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or st.st_mode & 0o077:
        if path not in _REFUSED:  # said once per process
            _REFUSED.add(path)
            print(f"fsms: not using {path} for compiled kernels (not a private folder of "
                  "this user); compiling without a disk cache", file=sys.stderr)
        return None
    return path


def jit_dir() -> Path | None:
    """Folder of the generated modules: ``cache_dir()/jit``, a private fallback, or None."""
    primary = cache_dir() / "jit"
    if _usable(primary):
        return primary
    return _private_dir()


def _write_atomic(path: Path, text: str, *, replace: bool) -> None:
    """Write ``text`` to ``path`` through a unique temporary file in the same folder.

    ``replace=False`` links the file into place only if no other process has (the first
    complete file wins); ``replace=True`` swaps a damaged file for the new one.
    """
    tmp = path.parent / f".{path.stem}.{os.getpid()}.{secrets.token_hex(8)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if replace:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)
            except FileExistsError:
                pass  # another process was first; the caller checks its file
            except OSError:  # a file system without hard links
                os.replace(tmp, path)
    finally:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass


def _read(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def _materialise(folder: Path, stem: str, text: str) -> tuple[Path, bool]:
    """Make ``folder/stem.py`` hold exactly ``text``; returns (path, written by us)."""
    path = folder / f"{stem}.py"
    found = _read(path)
    if found == text:
        return path, False
    if found is None:
        _write_atomic(path, text, replace=False)
        if _read(path) == text:
            return path, True
    # damaged (truncated, emptied, edited) or a stranger's file under our name: rebuild
    _write_atomic(path, text, replace=True)
    if _read(path) != text:
        raise OSError(f"cannot write a correct {path}")
    return path, True


# ------------------------------------------------------------------ loading

def _execute(name: str, text: str, filename: str, *, cached: bool) -> ModuleType:
    mod = ModuleType(name)
    mod.__file__ = filename
    code = compile(text, filename, "exec")
    if not cached:  # tracebacks and inspect find the text of a module without a file
        linecache.cache[filename] = (len(text), None, text.splitlines(True), filename)
    if not cached:
        backend.without_file(name)
    sys.modules[name] = mod
    try:
        exec(code, mod.__dict__)  # noqa: S102 - our generated (and hash-checked) source
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod


def load_generated(kind: str, source: str, *, label: str | None = None,
                   disk: bool = True) -> ModuleType:
    """Import generated ``source`` as a module (written once to the cache, see above).

    ``kind`` names the family (``simulate``, ``plant``, ``batch``...): it starts the file
    name.  ``label`` (e.g. the model structure) is what the compile notice names.
    ``disk=False`` executes it from memory (no file, no numba disk cache).  Loaded once per
    process: a second call with the same source returns the same module.
    """
    if not kind.isidentifier():
        raise ValueError(f"kind must be an identifier, not {kind!r}")
    digest, compiles = _hash(source)
    stem = f"{kind}_{digest[:16]}"
    with _LOCK:
        mod = _LOADED.get(digest)
        if mod is not None:
            return mod
        text = _file_text(kind, source)
        folder = jit_dir() if disk else None
        path = None
        written = True
        if folder is not None:
            try:
                path, written = _materialise(folder, stem, text)
            except OSError as exc:
                print(f"fsms: cannot write generated module in {folder} ({exc}); "
                      "compiling without a disk cache", file=sys.stderr)
                path = None
        name = f"_fsms_generated_{stem}"
        cold = compiles and (written or path is None or not _has_numba_cache(path))
        with compile_notice(label or kind, kind=kind, cold=cold):
            if path is None:
                mod = _execute(name, text, f"<fsms generated {stem}>", cached=False)
            else:
                mod = _execute(name, text, str(path), cached=True)
        _LOADED[digest] = mod
        return mod


# ------------------------------------------------------------------ telling the user

def _pycache(path: Path) -> Path:
    return path.parent / "__pycache__"


def _has_numba_cache(path: Path, function: str = "*") -> bool:
    return any(_pycache(path).glob(f"{path.stem}.{function}-*.nbi"))


def cold_functions(mod: ModuleType, names) -> list[str]:
    """The functions of generated module ``mod`` among ``names`` that numba will compile on
    their first call (no cached machine code and not yet compiled in this process)."""
    if not backend.available():
        return []
    path = Path(mod.__file__) if mod.__file__ and not mod.__file__.startswith("<") else None
    cold = []
    for n in names:
        fn = getattr(mod, n)
        if getattr(fn, "signatures", None):
            continue
        if path is None or not _has_numba_cache(path, n):
            cold.append(n)
    return cold


def _quiet() -> bool:
    return os.environ.get("FSMS_QUIET", "").strip().lower() not in ("", "0", "no", "false",
                                                                        "off")


def _estimates_file() -> Path | None:
    folder = jit_dir()
    return None if folder is None else folder / "compile-seconds.json"


def _estimate(kind: str) -> float:
    path = _estimates_file()
    try:
        return float(json.loads(path.read_text())[kind]) if path else _DEFAULT_ESTIMATE_S
    except (OSError, ValueError, KeyError, TypeError):
        return _DEFAULT_ESTIMATE_S


def _record(kind: str, seconds: float) -> None:
    path = _estimates_file()
    if path is None:
        return
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            data = {}
    except (OSError, ValueError):
        data = {}
    data[kind] = round(seconds, 1)
    try:
        _write_atomic(path, json.dumps(data), replace=True)
    except OSError:
        pass


_ACTIVE = threading.local()


@contextmanager
def compile_notice(label: str, *, kind: str = "kernels", cold: bool = True,
                   delay: float | None = None):
    """Tell the user on stderr that the block compiles kernels: when ``cold``, numba is in
    use, ``FSMS_QUIET`` is not set and the block is still running after ``delay`` seconds
    (default :data:`NOTICE_DELAY_S`: loading cached machine code is quicker).  On a
    terminal the elapsed time ticks."""
    if not cold or not backend.available() or _quiet() or getattr(_ACTIVE, "on", False):
        yield
        return
    delay = NOTICE_DELAY_S if delay is None else delay
    stream = sys.stderr
    tty = bool(getattr(stream, "isatty", lambda: False)())
    head = f"fsms: compiling kernels for {label} (once, ~{_estimate(kind):.0f} s)..."
    t0 = time.monotonic()
    stop = threading.Event()
    shown = threading.Event()

    def tell():
        if stop.wait(delay):
            return
        stream.write(head if tty else head + "\n")
        stream.flush()
        shown.set()
        while tty and not stop.wait(1.0):
            stream.write(f"\r{head} {time.monotonic() - t0:.0f} s")
            stream.flush()

    teller = threading.Thread(target=tell, daemon=True)
    teller.start()
    _ACTIVE.on = True
    ok = False
    try:
        yield
        ok = True
    finally:
        _ACTIVE.on = False
        stop.set()
        teller.join()
        elapsed = time.monotonic() - t0
        if shown.is_set():
            end = f"done in {elapsed:.0f} s" if ok else "failed"
            stream.write(f"\r{head} {end}\n" if tty
                         else f"fsms: kernels for {label} {end}\n")
            stream.flush()
            if ok:
                _record(kind, elapsed)
