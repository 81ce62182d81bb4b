"""Target detector of the GDC (paper section 3.2, Fig. 3b): a YOLOv5-architecture network, its
training data, training, evaluation and export. What the GDC runs of it, :class:`Detector`, is
in :mod:`des_lgcnn_grasp.runtime.detector`. See docs/detector.md.
"""
