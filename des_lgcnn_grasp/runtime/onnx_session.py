"""Running an exported grasp network: the ONNX Runtime session (no torch, no onnx package)."""

from __future__ import annotations


def ort_session(data: bytes, threads: int = 2):
    """An ONNX Runtime CPU session with ``threads`` intra-op threads (one inter-op)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
