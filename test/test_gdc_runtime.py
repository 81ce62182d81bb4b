"""GDC's runtime (des_lgcnn_grasp.runtime) runs the shipped ONNX exports with ONNX Runtime and
imports nothing of the learning side (datasets, training, export, benches), nor torch; each
export is the checkpoint it came from."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from des_lgcnn_grasp.export import max_abs_difference
from des_lgcnn_grasp.networks import load_checkpoint
from des_lgcnn_grasp.runtime.inference import GraspPredictor
from quadruped_grasp.robot_model import resolve_model_path

REPO = Path(__file__).resolve().parents[1]

NETS = ("des_lgcnn_rgbd", "des_lgcnn_d", "des_lgcnn_rgb", "ggcnn2_rgbd", "grconvnet_rgbd")
# retrained on the hard set (README "Grasp networks"); GDC still loads the ones above
V3_NETS = (
    "des_lgcnn_rgbd",
    "des_lgcnn_rgbd_sgd",
    "des_lgcnn_d",
    "des_lgcnn_rgb",
    "ggcnn2_rgbd",
    "grconvnet_rgbd",
)


# What gdc must run without: the learning side of des_lgcnn_grasp, torch and the onnx package
# (the shipped exports run on ONNX Runtime alone).
LEARNING = (
    "datasets",
    "train",
    "evaluate",
    "bench",
    "export",
    "cli",
    "report",
    "networks",
    "yolo.data",
    "yolo.train",
    "yolo.evaluate",
    "yolo.export",
    "yolo.cli",
    "yolo.loss",
    "yolo.model",
)
BLOCKED = (*(f"des_lgcnn_grasp.{m}" for m in LEARNING), "torch", "torchvision", "onnx")
# The checkpoint fallbacks (a .pt instead of an export) need torch and the network
# definitions: imported only inside the function that loads a checkpoint.
CHECKPOINT_ONLY = {
    "des_lgcnn_grasp.networks",
    "des_lgcnn_grasp.export",
    "des_lgcnn_grasp.yolo.model",
    "torch",
}
RUNTIME = REPO / "des_lgcnn_grasp" / "runtime"


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(absolute module name, at module level) of every import in a runtime module."""
    package = ["des_lgcnn_grasp", "runtime"]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            out.append((".".join([*base, node.module] if node.module else base), id(node) in top))
    return out


def _blocked(name: str, blocked) -> bool:
    return any(name == b or name.startswith(b + ".") for b in blocked)


def test_the_runtime_imports_nothing_of_the_learning_side():
    bad = []
    for path in sorted(RUNTIME.glob("*.py")):
        for name, module_level in _imports(path):
            if _blocked(name, BLOCKED) and (module_level or name not in CHECKPOINT_ONLY):
                bad.append(f"{path.name}: {name}")
    assert not bad, bad


def test_the_check_catches_a_learning_import():
    assert _blocked("des_lgcnn_grasp.datasets.labels", BLOCKED)
    assert _blocked("torch.nn", BLOCKED) and not _blocked("torchaudio", BLOCKED)
    assert not _blocked("des_lgcnn_grasp.runtime.detector", BLOCKED)


def test_the_runtime_and_the_node_build_gdc_from_the_shipped_models_with_learning_blocked():
    """Every runtime module and gdc_node import, and the pipeline and controller are built from
    the shipped models and run on a frame, with the learning side, torch and onnx unimportable."""
    code = (
        "import importlib, pkgutil, sys\n"
        f"BLOCKED = {BLOCKED!r}\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if any(name == b or name.startswith(b + '.') for b in BLOCKED):\n"
        "            raise ImportError(f'{name} is blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import des_lgcnn_grasp.runtime as runtime\n"
        "for m in pkgutil.iter_modules(runtime.__path__):\n"
        "    importlib.import_module(f'des_lgcnn_grasp.runtime.{m.name}')\n"
        "import numpy as np\n"
        "from des_lgcnn_grasp.gdc_node import GdcNode, main\n"
        "from des_lgcnn_grasp.runtime.config import GdcNodeConfig\n"
        "from des_lgcnn_grasp.runtime.controller import CameraFrame, GraspDetectionController\n"
        "from des_lgcnn_grasp.runtime.detector import Detector\n"
        "from des_lgcnn_grasp.runtime.inference import GraspPredictor\n"
        "from des_lgcnn_grasp.runtime.pipeline import GdcPipeline\n"
        "from quadruped_grasp.camera import PinholeIntrinsics\n"
        "from quadruped_grasp.robot_model import resolve_model_path as r\n"
        "from quadruped_grasp.standing import standing_joint_positions\n"
        "c = GdcNodeConfig()\n"
        "p = GraspPredictor(r(c.grasp_model), threads=1)\n"
        "assert p.backend == 'onnx', p.backend\n"
        "d = Detector.from_files(r(c.detector_model), r(c.detector_classes))\n"
        "gdc = GraspDetectionController(GdcPipeline(d, p, config=c.pipeline), c, d.names)\n"
        "pose = standing_joint_positions()\n"
        "gdc.on_joint_state(1.0, list(pose), list(pose.values()), [])\n"
        "k = PinholeIntrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)\n"
        "rgb, depth = np.full((48, 64, 3), 90, np.uint8), np.full((48, 64), 0.8, np.float32)\n"
        "s = (64, 48)\n"
        "print(gdc.process(CameraFrame(1.0, s, s, s, lambda: (rgb, depth, k))).reason)\n"
        "s = p.input_size\n"
        "maps = p.raw_maps(np.zeros((s, s, 3), np.uint8), np.full((s, s), 0.8, np.float32))\n"
        "assert len(maps) == 4\n"
        "print(sorted(m for m in ('torch', 'onnx', 'torchvision') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["no_target", "[]"], out.stdout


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
    maps = runtime.raw_maps(
        rgb if "rgb" in runtime.modality else None, depth if "d" in runtime.modality else None
    )
    assert len(maps) == 4 and all(m.shape == (s, s) for m in maps)


def test_a_torch_backend_is_refused_for_an_onnx_file():
    with pytest.raises(ValueError, match="ONNX"):
        GraspPredictor(resolve_model_path("nets/des_lgcnn_rgbd.onnx"), backend="torch")
