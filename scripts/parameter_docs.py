"""Write the parameter tables of docs/muscle_node.md and docs/protocol_player.md from the
ParameterSpec tables in the code (``--check``: only say whether they are up to date).

    python scripts/parameter_docs.py [--check]

Exit status: 0 written (or up to date), 1 with --check when a table differs.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from xbridge_ros.ros.parameter_docs import documented_tables  # noqa: E402
from xbridge_ros.ros.parameters import replace_table  # noqa: E402


def main(argv: list[str]) -> int:
    check = "--check" in argv
    stale = []
    for name, (doc, table_md) in documented_tables().items():
        path = ROOT / doc
        text = path.read_text()
        new = replace_table(text, name, table_md)
        if new != text:
            stale.append(doc)
            if not check:
                path.write_text(new)
    if stale:
        print(("out of date: " if check else "wrote: ") + ", ".join(stale))
    return 1 if check and stale else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
