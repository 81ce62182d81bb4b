"""What gdc runs: the detector's and the grasp network's inference (ONNX Runtime), the decoding
(eq. 8-10), the pipeline (eq. 8-13), frame matching, the d_min gate and the controller that
holds them (:mod:`.controller`). Nothing here imports the dataset generators, training, export
or the benchmarks; a ``.pt`` checkpoint instead of an ONNX export needs torch and the network
definitions, imported only then."""
