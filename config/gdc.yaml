# gdc_node (Grasp Detection Controller, docs/gdc.md). Every parameter and its default is declared
# from des_lgcnn_grasp.runtime.config.GdcNodeConfig (docs/parameters.md lists them); this file holds
# only what differs. d_min, d_min_margin and resume_hysteresis are shared with jtp (one
# definition, quadruped_grasp.approach; grasp_launch --param '*:d_min:=V' sets both): gdc stops
# detecting at d_min + d_min_margin and resumes beyond that + resume_hysteresis. The models are
# int8 by default, the grasp network the v4 one (docs/gdc.md "Speed"); today's float pipeline:
# detector_model: nets/yolo_supply.onnx, detector_region_model: '', grasp_model:
# nets/des_lgcnn_rgbd.onnx.
/**/gdc:
  ros__parameters: {}  # nothing differs from the defaults
