"""Functions a reader can take in: none in cosim/ or plant/ runs past 80 lines, but the few listed here, each with
its reason; none of them a compiled kernel (whose parts are named helpers of their own)."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LIMIT = 80
EXCEPTIONS = {
    # argparse's declarations of every subcommand and its options, in the order --help shows them
    "cosim/cli.py:build_parser",
    # the scenario file's keys checked one by one at the boundary, each with the message that names it
    "cosim/core/scenario.py:scenario_from_dict",
}
KERNEL_FILES = ("plant/kernels.py", "plant/kernel_geometry.py", "plant/contact_kernel.py", "plant/grip_kernel.py",
                "plant/belt_kernel.py", "plant/box_kernel.py", "plant/muscle_kernel.py", "plant/compiled.py",
                "cosim/core/compiled_loop.py")


def long_functions() -> dict[str, int]:
    """'path:function' -> length in lines, for every function (methods and nested ones too) past LIMIT."""
    found = {}
    for package in ("cosim", "plant"):
        for path in sorted((REPO / package).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    length = node.end_lineno - node.lineno + 1
                    if length > LIMIT:
                        found[f"{path.relative_to(REPO).as_posix()}:{node.name}"] = length
    return found


def test_no_function_is_longer_than_80_lines_but_the_listed_ones() -> None:
    found = long_functions()
    unlisted = {name: n for name, n in found.items() if name not in EXCEPTIONS}
    assert not unlisted, f"functions over {LIMIT} lines (split them, or list one with its reason): {unlisted}"
    stale = EXCEPTIONS - set(found)
    assert not stale, f"listed but no longer over {LIMIT} lines (drop the entry): {sorted(stale)}"


def test_the_exception_list_is_short_and_holds_no_kernel() -> None:
    assert len(EXCEPTIONS) <= 5
    assert not [name for name in EXCEPTIONS if name.split(":")[0] in KERNEL_FILES]
    for name in EXCEPTIONS:                      # every kernel file named above exists (the list is not stale)
        assert (REPO / name.split(":")[0]).is_file(), name
    for path in KERNEL_FILES:
        assert (REPO / path).is_file(), path
