"""Write the TA-40 URDFs (bare, and with each tool) from the DH table, or check them.

Usage:
    python scripts/make_urdf.py           # (re)write the file
    python scripts/make_urdf.py --check   # exit 1 if the file on disk differs
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# Lets the script run from a source tree where ta40_task is not installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ta40_task.assets import urdf_path
from ta40_task.kinematics.robot import TA40
from ta40_task.sim.urdf import TOOL_URDF_NAMES, make_urdf_for_tool


def main(argv: list[str] | None = None) -> int:
    """Run the script.

    Args:
        argv: Command-line arguments without the program name; ``None`` reads ``sys.argv``.

    Returns:
        Exit status: 0 on success, 1 if ``--check`` finds the file missing or different.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="do not write; exit 1 if the file on disk differs"
    )
    args = parser.parse_args(argv)
    for kind, name in TOOL_URDF_NAMES.items():
        path = urdf_path(name)
        expected = make_urdf_for_tool(kind, TA40).encode("utf-8")
        if args.check:
            if not path.is_file() or path.read_bytes() != expected:
                print(f"{path} is out of date: run python scripts/make_urdf.py", file=sys.stderr)
                return 1
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(expected)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
