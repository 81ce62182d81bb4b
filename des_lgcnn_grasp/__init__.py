"""Grasp Detection Controller library: DES-LGCNN and baselines, grasp datasets, training,
evaluation, benchmark and the inference API (see docs/des_lgcnn.md)."""
