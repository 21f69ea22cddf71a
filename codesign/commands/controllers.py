"""``codesign controllers``: every registered controller, its provenance and its parameters."""

from __future__ import annotations

import argparse

NAME = "controllers"
HELP = "list the controllers, where each comes from, and their parameters with defaults"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("names", nargs="*", help="only these controllers")


def main(args: argparse.Namespace) -> int:
    from codesign.controllers.base import CONTROLLERS, controller_spec
    from codesign.params import params_doc

    controller_spec("robust")  # loads the registry
    for name in args.names or sorted(CONTROLLERS):
        spec = controller_spec(name)
        print(f"{name}: {spec.description}\n  provenance: {spec.provenance}\n  module: {CONTROLLERS.module_of(name)}")
        for field, default, doc in params_doc(spec.config):
            print(f"  {name}.{field} = {default!r}  {doc}")
        print()
    return 0
