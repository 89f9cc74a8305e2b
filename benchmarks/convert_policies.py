"""Convert policy files and checkpoints of the old pickled format to plain data, in place.

    python benchmarks/convert_policies.py hypo_bench/data          # every .pt under a folder
    python benchmarks/convert_policies.py runs/x/checkpoints/last.pt

The old format (policy format 2, checkpoint format 1) pickled gymnasium spaces, numpy RNG states and,
for football, a live simulator object, so reading it needs ``torch.load(weights_only=False)``, which
runs whatever the file holds. This script does that read, so run it only on files you trust (the
shipped data, your own runs); the harness itself refuses such files. Each file is rewritten with
:func:`hypo_bench.files.save_state` and read back with the safe loader before it replaces the old one;
a file already in the plain format is left alone. A data folder's ``references.json`` records the
conversion under ``converted``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import torch

from hypo_bench.files import atomic_write_text, load_state, save_state
from hypo_bench.policies import POLICY_FORMAT, load_policy
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import CHECKPOINT_FORMAT, load_checkpoint

OLD_POLICY_FORMAT, OLD_CHECKPOINT_FORMAT = 2, 1
COMMAND = "python benchmarks/convert_policies.py"


def _plain_sim_state(sim_state: Any) -> Any:
    """An old football state held the simulator object itself; its ``get_state`` gives the plain one."""
    if isinstance(sim_state, dict) and callable(getattr(sim_state.get("sim"), "get_state", None)):
        return {**sim_state, "sim": sim_state["sim"].get_state()}
    return sim_state


def convert(path: Path) -> str:
    """Rewrite one file in the plain format; returns what was done."""
    try:
        load_state(path, "file")
        return "already plain data"
    except HarnessError:
        pass
    old = torch.load(path, map_location="cpu", weights_only=False)  # trusted input only (see above)
    if not isinstance(old, dict):
        raise HarnessError(f"{path} is not a hypo-bench policy file or checkpoint")
    if old.get("format") == OLD_POLICY_FORMAT and "policy" in old and "algorithm" not in old:
        new, check, label = {**old, "format": POLICY_FORMAT}, load_policy, "policy"
    elif old.get("format") == OLD_CHECKPOINT_FORMAT and "algorithm" in old:
        sims = old.get("sim_states")
        new = {**old, "format": CHECKPOINT_FORMAT,
               "sim_states": None if sims is None else [_plain_sim_state(s) for s in sims]}
        check, label = load_checkpoint, "checkpoint"
    else:
        raise HarnessError(f"{path}: format {old.get('format')!r} is neither policy format {OLD_POLICY_FORMAT} "
                           f"nor checkpoint format {OLD_CHECKPOINT_FORMAT}")
    tmp = path.with_name(f".{path.name}.converted")
    try:
        save_state(new, tmp)
        check(tmp)  # the safe loader reads it back before it replaces the old file
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return f"{label} format {old['format']} -> {new['format']}"


def _note(folder: Path) -> None:
    refs_path = folder / "references.json"
    if refs_path.is_file():
        refs = json.loads(refs_path.read_text())
        refs["converted"] = {"command": f"{COMMAND} {folder}",
                             "what": f"expert.pt and partial_expert.pt from policy format {OLD_POLICY_FORMAT} "
                                     f"(pickled objects) to {POLICY_FORMAT} (plain data); same weights"}
        atomic_write_text(refs_path, json.dumps(refs, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help=".pt files, or folders to convert every .pt under")
    args = parser.parse_args(argv)
    files = sorted({p for a in args.paths for p in ([a] if a.is_file() else a.rglob("*.pt"))})
    if not files:
        print(f"{COMMAND}: no .pt files in {' '.join(map(str, args.paths))}", file=sys.stderr)
        return 2
    try:
        for path in files:
            done = convert(path)
            print(f"{path}: {done}")
            if done.startswith("policy"):
                _note(path.parent)
    except HarnessError as exc:
        print(f"{COMMAND}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
