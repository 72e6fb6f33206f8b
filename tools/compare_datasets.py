"""Are two datasets' parts the same bytes?

    python tools/compare_datasets.py A B

Every chunk must be byte-identical; Zarr metadata may differ only in the creation time, the
dataset's own folder in recorded commands, and the run id that newer parts record.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def metadata(path: Path, root: Path) -> dict:
    node = json.loads(path.read_text().replace(str(root), "<DS>"))
    attrs = node.get("attributes", {})
    attrs.pop("created", None)
    attrs.get("producer", {}).pop("run", None)
    return node


def differences(a: Path, b: Path) -> list[str]:
    found = []
    for part in sorted(p.name for p in (a / "parts").iterdir()):
        files_a = sorted(p.relative_to(a / "parts" / part) for p in (a / "parts" / part).rglob("*") if p.is_file())
        files_b = sorted(p.relative_to(b / "parts" / part) for p in (b / "parts" / part).rglob("*") if p.is_file())
        if files_a != files_b:
            found.append(f"{part}: the file lists differ")
            continue
        for rel in files_a:
            fa, fb = a / "parts" / part / rel, b / "parts" / part / rel
            if fa.read_bytes() == fb.read_bytes():
                continue
            if rel.name != "zarr.json" or metadata(fa, a) != metadata(fb, b):
                found.append(f"{part}/{rel}: differs")
    return found


def main() -> None:
    found = differences(Path(sys.argv[1]), Path(sys.argv[2]))
    print("\n".join(found) or "parts identical but for creation time, recorded folder and run id")
    sys.exit(1 if found else 0)


if __name__ == "__main__":
    main()
