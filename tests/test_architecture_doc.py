"""docs/architecture.md stays true: every module of src/fsms has its line."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "fsms"


def _listed(doc: str, path: Path) -> bool:
    rel = path.relative_to(SRC).as_posix()
    parent = path.parent.relative_to(SRC).as_posix()
    if f"`{rel}`" in doc:
        return True
    for anc in path.relative_to(SRC).parents:  # a package described as a whole
        if anc.as_posix() != "." and f"`{anc.as_posix()}/`" in doc:
            return True
    # rows that group several modules of one package: `report/paper.py`, `demo.py`, ...
    return parent != "." and f"`{path.name}`" in doc and f"`{parent}/" in doc


def test_every_module_has_a_line():
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [p.relative_to(SRC).as_posix() for p in sorted(SRC.rglob("*.py"))
               if "__pycache__" not in p.parts and not _listed(doc, p)]
    assert not missing, f"docs/architecture.md has no line for: {', '.join(missing)}"


def test_the_check_notices_a_missing_module():
    assert not _listed("| `params.py` | rig parameters |", SRC / "names.py")
    assert _listed("| `names.py` | the registry |", SRC / "names.py")
