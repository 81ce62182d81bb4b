"""What the project's command lines share: the options several of them take, with one name,
type and help each (``add_options``), the start (``parse_args``: the machine's calibration
measured before the work it is the context of) and the command line a result records
(``command_line``). Their ending is ``quadruped_grasp.results.write_results``. No ROS here."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from quadruped_grasp.machine import machine_info

# An option's default that makes it required (``add_options(parser, seed=REQUIRED)``).
REQUIRED = object()

# name -> (flag, add_argument's keywords but the default: each CLI gives its own)
OPTIONS: dict[str, tuple[str, dict]] = {
    "json": ("--json", {"type": Path, "metavar": "PATH", "help": "write the result here"}),
    "seed": ("--seed", {"type": int, "help": "the (first) random seed"}),
    "mode": (
        "--mode",
        {
            "choices": ("lockstep", "realtime"),
            "help": "the simulator's clock: lockstep (each step waits for the graph) or real time",
        },
    ),
    "domain": ("--domain", {"type": int, "metavar": "ID", "help": "ROS_DOMAIN_ID of the graph"}),
    "log_dir": ("--log-dir", {"type": Path, "metavar": "DIR", "help": "each node's output here"}),
    "threads": ("--threads", {"type": int, "help": "intra-op threads"}),
    "quiet": ("--quiet", {"action": "store_true", "help": "no progress bars"}),
}


def add_options(
    parser: argparse.ArgumentParser,
    *,
    help: Mapping[str, str] | None = None,
    **defaults: object,
) -> argparse.ArgumentParser:
    """Add the common options named by ``defaults`` to ``parser``, each with its default
    there (``REQUIRED``: none, the option must be given); ``help`` replaces an option's help
    where a CLI says more. Returns ``parser``."""
    unknown = sorted((set(defaults) - set(OPTIONS)) | (set(help or {}) - set(defaults)))
    if unknown:
        raise ValueError(f"add_options: {unknown} (common options: {sorted(OPTIONS)})")
    for name, default in defaults.items():
        flag, kwargs = OPTIONS[name]
        kwargs = {**kwargs, **({"help": help[name]} if help and name in help else {})}
        if default is REQUIRED:
            kwargs["required"] = True
        else:
            kwargs["default"] = default
        parser.add_argument(flag, **kwargs)
    return parser


def parse_args(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None = None
) -> argparse.Namespace:
    """``parser``'s arguments, then the machine's calibration (measured once per process, and
    before the work, which would otherwise load the machine it measures)."""
    args = parser.parse_args(argv)
    machine_info()
    return args


def command_line(program: str, argv: Sequence[str] | None = None) -> str:
    """``program`` with the arguments it was given (``argv``, else the process's), as a
    result records how it was made."""
    return " ".join([program, *(argv or sys.argv[1:])])
