#!/usr/bin/env python3
"""The attack suite (issue 14's case table) against a graph: ``grasp_attack`` from the source
tree. ``scripts/attack_graph.py --launch`` starts a lockstep static graph and attacks it;
``--domain N`` attacks one that runs; ``--list`` names the cases."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from grasp_eval.attack import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
