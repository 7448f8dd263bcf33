"""`fruitmap species list | show`: the species definitions fruitmap ships, or one file's."""

from __future__ import annotations

import json


def register(subparsers) -> None:
    species = subparsers.add_parser("species", help="list and show species definitions")
    which = species.add_subparsers(dest="species_command", metavar="ACTION", required=True)

    listing = which.add_parser("list", help="the shipped species, one a line")
    listing.add_argument("--json", action="store_true", help="every definition as JSON")
    listing.set_defaults(func=run_list)

    show = which.add_parser(
        "show",
        help="print a species definition as YAML (or JSON)",
        description="Print a shipped species' definition, or validate and print a file's.",
    )
    show.add_argument("name", nargs="?", help="shipped species name")
    show.add_argument("--definition", metavar="FILE", help="validate and print this file instead")
    show.add_argument("--json", action="store_true", help="JSON instead of YAML")
    show.set_defaults(func=run_show)


def run_list(args) -> int:
    from fruitmap.species import SPECIES

    if args.json:
        print(json.dumps([d.document() for d in SPECIES.values()], indent=2))
        return 0
    for definition in SPECIES.values():
        low, high = definition.height_range_m
        print(
            f"{definition.name}: radius bound {definition.radius_bound_m} m, height "
            f"{1000 * low:.0f}-{1000 * high:.0f} mm, classes {', '.join(definition.class_names)}"
        )
    return 0


def run_show(args) -> int:
    from fruitmap.errors import InvalidArgumentError
    from fruitmap.species import species_info
    from fruitmap.species_definition import read_definition

    if args.definition:
        definition = read_definition(args.definition)
        if args.name and args.name != definition.name:
            raise InvalidArgumentError(
                f"{args.definition} defines {definition.name!r}, not {args.name!r}",
                reason="PRIOR_SPECIES_MISMATCH",
            )
    elif args.name:
        definition = species_info(args.name)
    else:
        raise InvalidArgumentError("name a species or give --definition FILE", reason="BAD_ARG")
    text = json.dumps(definition.document(), indent=2) + "\n" if args.json else definition.to_yaml()
    print(text, end="")
    return 0
