"""GDC runs the shipped ONNX exports with ONNX Runtime and never imports torch; each export is
the checkpoint it came from."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from des_lgcnn_grasp.export import max_abs_difference
from des_lgcnn_grasp.inference import GraspPredictor
from des_lgcnn_grasp.networks import load_checkpoint
from quadruped_grasp.robot_model import resolve_model_path

NETS = ("des_lgcnn_rgbd", "des_lgcnn_d", "des_lgcnn_rgb", "ggcnn2_rgbd", "grconvnet_rgbd")
# retrained on the hard set (README "Grasp networks"); GDC still loads the ones above
V3_NETS = ("des_lgcnn_rgbd", "des_lgcnn_rgbd_sgd", "des_lgcnn_d", "des_lgcnn_rgb", "ggcnn2_rgbd",
           "grconvnet_rgbd")  # fmt: skip


def test_the_gdc_node_loads_its_networks_without_torch():
    code = (
        "import sys\n"
        "from des_lgcnn_grasp.gdc_node import GdcNode\n"
        "from des_lgcnn_grasp.gdc_pipeline import GdcNodeConfig\n"
        "from des_lgcnn_grasp.inference import GraspPredictor\n"
        "from des_lgcnn_grasp.yolo.infer import Detector\n"
        "from quadruped_grasp.robot_model import resolve_model_path as r\n"
        "c = GdcNodeConfig()\n"
        "p = GraspPredictor(r(c.grasp_model), threads=1)\n"
        "Detector.from_files(r(c.detector_model), r(c.detector_classes))\n"
        "assert p.backend == 'onnx', p.backend\n"
        "print(sorted(m for m in ('torch', 'onnx', 'torchvision') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize("net", [*NETS, *(f"v3/{n}" for n in V3_NETS)])
def test_each_shipped_export_is_its_checkpoint(net):
    onnx_path = resolve_model_path(f"nets/{net}.onnx")
    model, _ = load_checkpoint(resolve_model_path(f"nets/{net}.pt"))
    runtime = GraspPredictor(onnx_path, threads=1)
    assert runtime.config == model.config
    assert max_abs_difference(model, onnx_path.read_bytes()) < 1e-4
    s = runtime.input_size
    rgb = np.zeros((s, s, 3), np.uint8)
    depth = np.full((s, s), 0.8, np.float32)
    maps = runtime.raw_maps(rgb if "rgb" in runtime.modality else None,
                            depth if "d" in runtime.modality else None)  # fmt: skip
    assert len(maps) == 4 and all(m.shape == (s, s) for m in maps)


def test_a_torch_backend_is_refused_for_an_onnx_file():
    with pytest.raises(ValueError, match="ONNX"):
        GraspPredictor(resolve_model_path("nets/des_lgcnn_rgbd.onnx"), backend="torch")
