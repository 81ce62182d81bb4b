"""The scenario CLI's options for a batch of episodes, as grasp_eval.scenario_batch reads them."""

from __future__ import annotations

import argparse


def batch_args(**kw) -> argparse.Namespace:
    """Lockstep episodes of 45 s without faults, distractors or extra parameters; ``kw`` on top."""
    base = dict(
        mode="lockstep",
        timeout=45.0,
        domain=None,
        gdc_restart=None,
        drop_frames=0.0,
        hide_target=None,
        param=[],
        distractors=0,
    )
    return argparse.Namespace(**{**base, **kw})
