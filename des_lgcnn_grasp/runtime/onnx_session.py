"""ONNX Runtime sessions for gdc's networks (no torch, no onnx package): one set of options for
the detector and the grasp network."""

from __future__ import annotations


def session_options(threads: int = 1):
    """CPU options: ``threads`` intra-op threads (gdc's ``threads``), one inter-op thread,
    sequential execution, every graph optimisation, warnings and errors only."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = int(threads)
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3
    return opts


def ort_session(data: bytes | str, threads: int = 1):
    """A CPU session on a model (its bytes or its path) with :func:`session_options`."""
    import onnxruntime as ort

    return ort.InferenceSession(data, session_options(threads), providers=["CPUExecutionProvider"])
