# gdc_node (Grasp Detection Controller, docs/gdc.md). Every parameter and its default is declared
# from des_lgcnn_grasp.gdc_pipeline.GdcNodeConfig (docs/parameters.md lists them); this file holds
# only what differs. gdc's d_min is the JTP's (0.20 m by default, both from one constant); it stops
# detecting at d_min + d_min_margin.
/**/gdc:
  ros__parameters: {}  # nothing differs from the defaults
