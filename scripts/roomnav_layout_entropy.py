"""Is the next room on the way to a target room predictable in the procedural houses? (issue 12)

    python scripts/roomnav_layout_entropy.py [--houses 60] [--seed 0] [--all-targets] [--json out.json]

Estimates p(next room type | current room type, target room type) over every (inside viewpoint,
target type) pair of the *training* houses of ``world: {houses, seed}`` and prints its
conditional entropy against chance: uniform over the room types that can follow the current room
in that house, and uniform over the types that follow the current room type in any training house;
beside them H(next | current) and the marginal H(next). The held-out figures score the
unseen-house pairs (val_unseen + test) under the training distribution. Targets are RoomNav's
(every type but the hallway and the stairs) unless ``--all-targets``. Definitions:
``langnav.tasks.roomnav.layout``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--houses", type=int, default=60, help="houses in all (a task's world.houses; default 60)")
    parser.add_argument("--seed", type=int, default=0, help="house seed (a task's world.seed)")
    parser.add_argument("--all-targets", action="store_true", help="count every room type as a target, the hallway and stairs too")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)

    from langnav.errors import LangnavError
    from langnav.io import write_json
    from langnav.tasks.roomnav.data import RoomNavDataConfig, target_type_ids
    from langnav.tasks.roomnav.layout import layout_entropy
    from langnav.tasks.roomnav.rooms import RoomMap
    from langnav.world.config import WorldConfig, synth_config
    from langnav.world.houses.synth import build_houses

    try:
        data = build_houses(synth_config(WorldConfig(houses=args.houses, seed=args.seed)))
        rooms = RoomMap.from_houses(data.world, data.houses)
        targets = None if args.all_targets else target_type_ids(rooms, RoomNavDataConfig())
        unseen = data.split_houses["val_unseen"] + data.split_houses["test"]
        ent = layout_entropy(rooms, data.split_houses["train"], heldout=unseen, targets=targets)
    except LangnavError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    e = ent.to_dict()
    e.update(houses_total=args.houses, seed=args.seed, targets="all" if targets is None else [rooms.types[int(k)] for k in targets])
    print(f"{ent.houses} training houses, {ent.pairs} (viewpoint, target) pairs; next room type, bits:")
    print(f"  H(next | current, target)       {ent.conditional_bits:.3f}")
    print(f"  H(next | current)               {ent.next_given_current_bits:.3f}")
    print(f"  H(next)                         {ent.marginal_bits:.3f}")
    print(f"  uniform over the current type's next types  {ent.uniform_global_bits:.3f}")
    print(f"  p(next | current, target) among this room's next types  {ent.options_conditional_bits:.3f}")
    print(f"  uniform over this room's next types         {ent.uniform_bits:.3f}")
    print(f"{ent.heldout_houses} unseen houses, {ent.heldout_pairs} pairs, under the training distribution:")
    print(f"  cross-entropy                   {ent.heldout_cross_entropy_bits:.3f}")
    print(f"  uniform over the current type's next types  {ent.heldout_uniform_global_bits:.3f}")
    print(f"  cross-entropy among this room's next types  {ent.heldout_options_cross_entropy_bits:.3f}")
    print(f"  uniform over this room's next types         {ent.heldout_uniform_bits:.3f}")
    ratio = ent.conditional_bits / ent.uniform_global_bits if ent.uniform_global_bits else float("nan")
    print(f"conditional / uniform (type level) = {ratio:.2f}")
    print(json.dumps(e))
    if args.json:
        write_json(args.json, e, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
