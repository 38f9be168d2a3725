"""Assemble docs/benchmarks.md from the per-benchmark result files docs/bench-*.md.

Each benchmark script writes its own docs/bench-<name>.md (so they can run independently);
this puts the latest of all of them on one page.   python benchmarks/collect.py
"""

from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"
ORDER = ["derive", "simulate", "identify", "control", "realtime"]


def main() -> None:
    files = sorted(DOCS.glob("bench-*.md"),
                   key=lambda p: (ORDER.index(p.stem[6:]) if p.stem[6:] in ORDER else 99, p.name))
    parts = ["# Benchmarks", "",
             "Latest measured results, one section per benchmark script in `benchmarks/`. Each",
             "compares fsms with the peer a user would pick instead, in the same run; the",
             "machine is a noisy 2-core VM, so medians and ratios are reported. Regenerate a",
             "section with its script (named in the section), then `python benchmarks/collect.py`.",
             ""]
    for f in files:
        text = f.read_text().strip().splitlines()
        if text and text[0].startswith("# "):
            text[0] = "#" + text[0]  # demote the file's title to a section
        parts += text + [""]
    (DOCS / "benchmarks.md").write_text("\n".join(parts))
    print(f"wrote {DOCS / 'benchmarks.md'} from {len(files)} file(s)")


if __name__ == "__main__":
    main()
