"""grasp_eval: the experiment harness (top floor): episodes, benches, ground truth, baselines.

It may import every package of the project; none of them imports it (docs/architecture.md).
"""
