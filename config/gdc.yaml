# gdc_node parameters (Grasp Detection Controller, docs/gdc.md).
gdc:
  ros__parameters:
    use_sim_time: true
    target_type: supply_bag          # class to grasp; /gdc/target_type changes it at run time
    detector_model: nets/yolo_supply.onnx     # relative paths: under models/
    detector_classes: nets/yolo_classes.txt
    grasp_model: nets/des_lgcnn_rgbd.pt        # the .onnx beside it is used when it matches
    min_detection_score: 0.25       # YOLOv5 score (objectness x class); world views score ~0.3+
    crop_fill: 0.55                  # object share of the square crop (as in training)
    box_margin: 0.05                 # grasps may lie this fraction of the box size outside it
    centre_prior: 0.35               # Gaussian weight around the box centre (std / box size); 0 = off
    border_margin_px: 4.0            # a box this close to the image border is truncated: rejected
    grasp_pitch: -1.5707963267948966 # theta_gp: grasp from above
    grasp_depth_offset: 0.03         # m past the seen surface along the approach axis
    d_min: 0.25                      # m: stop detecting once the EE is this close to the grasp
                                     # (closer, poses are ~7 cm off: gdc_eval --approach)
    track_candidates: 5              # quality peaks considered to keep the previous grasp (1 = off)
    track_quality_ratio: 0.7         # a peak nearer the previous grasp wins if this good vs the best
    track_max_age: 0.5               # s: older previous grasps do not steer the next one
    stamp_tolerance: 0.005           # s: colour / depth / CameraInfo stamps must agree
    joint_state_timeout: 0.5         # s: older joint states cannot place a grasp
    threads: 1                       # per network; 2 only helps on an idle machine
    publish_debug_image: true
