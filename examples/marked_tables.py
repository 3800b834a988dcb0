"""Markdown tables generated into a page: the one implementation behind
`examples/reproduce/tables.py` (`<!-- table: TITLE -->`) and `examples/bench/tables.py`
(`<!-- bench: NAME -->`).

A marker line is followed by a blank line, the table, and a blank line; `fill` replaces what
follows each marker with the table of its name, `check` reports each line that differs.
"""
from pathlib import Path


def fill(page, marker, tables, doc):
    """`page` (the text of `doc`) with the table after each `<!-- MARKER: NAME -->` replaced by
    `tables[NAME]` (a string: the table's lines)."""
    head = f"<!-- {marker}: "
    lines, out, i = page.splitlines(), [], 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        i += 1
        if line.startswith(head) and line.endswith(" -->"):
            name = line[len(head):-len(" -->")]
            if name not in tables:
                raise SystemExit(f"{doc}: no {marker} table named {name!r} (known: {', '.join(tables)})")
            while i < len(lines) and (lines[i].startswith("|") or lines[i] == ""):
                i += 1
            out.extend(["", tables[name], ""])
    return "\n".join(out) + "\n"


def fill_or_check(mode, doc, marker, tables, source, fix):
    """`--fill`: rewrites `doc`; `--check`: exits 1 naming each line of `doc` that differs from
    what `source` gives (`fix`: the command that mends it)."""
    doc = Path(doc)
    page = doc.read_text()
    filled = fill(page, marker, tables, doc)
    if mode == "--fill":
        doc.write_text(filled)
        return
    stale = [
        f"{doc}:{k + 1}: the page says\n  {a}\n{source} gives\n  {b}"
        for k, (a, b) in enumerate(zip(page.splitlines(), filled.splitlines()))
        if a != b
    ]
    if stale or len(page.splitlines()) != len(filled.splitlines()):
        raise SystemExit("\n".join(stale or [f"{doc}: a table's length differs from {source}'s"]) + f"\n(fix: {fix}, then reread the prose)")
    print(f"{doc}: every marked table matches {source}")
