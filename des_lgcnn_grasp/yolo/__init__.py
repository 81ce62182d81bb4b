"""Target detector of the GDC (paper section 3.2, Fig. 3b): a YOLOv5-architecture network.

The GDC calls :class:`Detector` on each wrist-camera frame and crops the best box of the
requested class for DES-LGCNN. See docs/detector.md.
"""

from des_lgcnn_grasp.yolo.infer import Detection, Detector, DetectorConfig

__all__ = ["Detection", "Detector", "DetectorConfig"]
