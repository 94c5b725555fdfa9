#!/usr/bin/env python3
"""Regenerates dogm-core/src/dataset/splits_data.rs from the installed nuscenes-devkit.

Usage (from the repository root, with the devkit installed in .venv):
    .venv/bin/python tools/gen_splits.py > dogm-core/src/dataset/splits_data.rs
The scene names are facts taken from `nuscenes.utils.splits`; each list is written as the scene
numbers NNNN of its `scene-NNNN` names, in the devkit's order.
"""
import re
import sys

from nuscenes.utils import splits

try:
    from importlib.metadata import version
    DEVKIT = version("nuscenes-devkit")
except Exception:  # pragma: no cover - metadata missing
    DEVKIT = "unknown"


def main() -> None:
    out = [
        "//! Scene numbers of the nuScenes devkit's predefined splits (data only, no code).",
        "//!",
        f"//! Generated from `nuscenes-devkit` {DEVKIT} (PyPI), module `nuscenes/utils/splits.py`, by",
        "//! `tools/gen_splits.py`: each list holds the scene `scene-NNNN` as the number `NNNN`, in the",
        "//! devkit's order.",
        "",
    ]
    for name in ["train", "val", "test", "mini_train", "mini_val"]:
        nums = []
        for scene in getattr(splits, name):
            m = re.fullmatch(r"scene-(\d{4})", scene)
            if not m:
                sys.exit(f"unexpected scene name {scene!r} in split {name}")
            nums.append(int(m.group(1)))
        out.append(f"/// `{name}` ({len(nums)} scenes).")
        out.append("#[rustfmt::skip]")
        out.append(f"pub(super) const {name.upper()}: [u16; {len(nums)}] = [")
        for i in range(0, len(nums), 16):
            out.append("    " + ", ".join(str(n) for n in nums[i:i + 16]) + ",")
        out.append("];")
        out.append("")
    sys.stdout.write("\n".join(out))


if __name__ == "__main__":
    main()
