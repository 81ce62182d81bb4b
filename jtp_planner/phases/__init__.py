"""The planner's phases, one unit each over a shared context (``context.py``)."""
