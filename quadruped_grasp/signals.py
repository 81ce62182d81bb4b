"""The stop signals a node and the launcher must receive (standard library only).

A process can start with SIGINT blocked: a Ray worker runs its tasks so, and a blocked mask is
inherited across fork and exec. A node that never sees SIGINT outlives its launcher; after a
``grasp_scenario --ray`` batch ten orphaned nodes were found. Every entry point unblocks them.
"""

from __future__ import annotations

import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def unblock_stop_signals() -> None:
    """Unblock SIGINT, SIGTERM and SIGHUP in this thread (the main thread at start-up)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
