"""``exohand design {sensitivity,optimize,fit,search}``: thin CLI over the design modules."""

from __future__ import annotations

import argparse
import importlib

from device.geometry import FINGERS

COMMANDS: dict[str, str] = {
    "sensitivity": "device.design.sensitivity",
    "optimize": "device.design.optimize",
    "fit": "device.design.fit",
    "search": "device.design.geometry_search",
}


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``design`` and its subcommands; each module adds its own arguments and ``run``."""
    design = sub.add_parser("design", help="link-length design tools (sec:optimization)")
    dsub = design.add_subparsers(dest="design_command", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = dsub.add_parser(name, help=(module.__doc__ or "").strip().splitlines()[0])
        p.add_argument("--finger", choices=FINGERS, default="index")
        module.add_arguments(p)
        p.set_defaults(func=module.run)
