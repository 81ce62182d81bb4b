"""Pixel-wise grasp networks: DES-LGCNN (paper section 3.2, Figure 4) and two baselines.

Every network maps an (N, C, H, W) image to four (N, 1, H, W) maps, in this order: grasp
quality (GQM), cos 2θ (GACM), sin 2θ (GASM) and normalised width (GWM). C is 1 (D), 3 (RGB) or 4
(RGB-D, depth first). H and W must be multiples of 8 for DES-LGCNN and of 4 for the baselines.

Checkpoints hold a ``state_dict`` plus the :class:`ModelConfig` as plain data, so they load with
``torch.load(..., weights_only=True)`` and never unpickle code.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from .runtime.model_config import (  # noqa: F401  (re-exported: the networks' contract)
    CHECKPOINT_FORMAT,
    MAP_NAMES,
    MODALITY_CHANNELS,
    ModelConfig,
    input_channels,
)


class GraspNet(nn.Module):
    """Base class: the shared loss (eq. 7) and the map contract."""

    config: ModelConfig

    def compute_loss(
        self, x: torch.Tensor, targets: tuple[torch.Tensor, ...]
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Forward pass and the eq. 7 loss."""
        return self.loss_from_outputs(self(x), targets)

    @staticmethod
    def loss_from_outputs(
        preds: tuple[torch.Tensor, ...], targets: tuple[torch.Tensor, ...]
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Sum of the MSEs of the four maps (eq. 7), plus the per-map values for logging."""
        if len(preds) != len(MAP_NAMES) or len(targets) != len(MAP_NAMES):
            raise ValueError(f"expected {len(MAP_NAMES)} predicted and target maps")
        losses = {
            name: F.mse_loss(p, t) for name, p, t in zip(MAP_NAMES, preds, targets, strict=True)
        }
        total = torch.stack(list(losses.values())).sum()
        return total, {k: float(v.detach()) for k, v in losses.items()}


# --------------------------------------------------------------------------------------------
# DES-LGCNN
# --------------------------------------------------------------------------------------------


def _conv_bn_relu(c_in: int, c_out: int, k: int = 3) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, k, padding=k // 2, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class Down(nn.Module):
    """DOWN_n_x: two 3x3 convolutions and a 2x2 max-pool (halves the feature map)."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.convs = nn.Sequential(_conv_bn_relu(c_in, c_out), _conv_bn_relu(c_out, c_out))
        self.pool = nn.MaxPool2d(2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pool(self.convs(x))


class Up(nn.Module):
    """UP_n_x: nearest-neighbour upsampling (eq. 2) then a 3x3 convolution (eq. 4).

    Replaces the transposed convolution of GG-CNN (eq. 1): the convolution restores the
    information between the repeated pixels at a fraction of the cost (eq. 3, eq. 6).
    """

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.conv = _conv_bn_relu(c_in, c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(self.up(x))


class DenseLayer(nn.Module):
    """BN-ReLU-1x1 bottleneck then BN-ReLU-3x3, output concatenated to the input (DenseNet)."""

    def __init__(self, c_in: int, growth: int, bottleneck: int = 4) -> None:
        super().__init__()
        mid = bottleneck * growth
        self.body = nn.Sequential(
            nn.BatchNorm2d(c_in),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_in, mid, 1, bias=False),
            nn.BatchNorm2d(mid),
            nn.ReLU(inplace=True),
            nn.Conv2d(mid, growth, 3, padding=1, bias=False),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, self.body(x)], dim=1)


class DenseBlock(nn.Module):
    """``layers`` dense layers and a 1x1 transition back to ``c_in`` channels.

    The short gradient paths of the dense connections keep training of the bottleneck stable
    (the paper adds them against exploding gradients, section 3.2).
    """

    def __init__(self, c_in: int, growth: int, layers: int) -> None:
        super().__init__()
        self.layers = nn.Sequential(*(DenseLayer(c_in + i * growth, growth) for i in range(layers)))
        self.transition = nn.Sequential(
            nn.BatchNorm2d(c_in + layers * growth),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_in + layers * growth, c_in, 1, bias=False),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.transition(self.layers(x))


def up_cost_ratio(side_in: int, ch_in: int, ch_out: int) -> float:
    """Eq. 6, (C_in x W_in) / (C_out x W_out), for an UP module that doubles the side length."""
    return (side_in * ch_in) / (2 * side_in * ch_out)


class DESLGCNN(GraspNet):
    """DES-LGCNN: DOWN modules, DenseBlocks, UP modules, four 1x1 heads.

    Our reading of Figure 4 (the figure itself is not in the text): a 3x3 feature layer ("the
    yellow part"), ``DOWN_2_c0 .. DOWN_8_c2`` (each halves the side), ``dense_blocks``
    DenseBlocks at 1/8 resolution, ``UP_4 .. UP_1`` back to the input size, and one 1x1
    convolution per output map. Channel counts satisfy eq. 6 < 1 for every UP module.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        opts = {
            "down_channels": (16, 32, 64),
            "up_channels": (48, 32, 24),
            "stem_channels": 16,
            "dense_blocks": 2,
            "dense_layers": 4,
            "growth": 16,
        }
        unknown = set(config.options) - set(opts)
        if unknown:
            raise ValueError(f"unknown DES-LGCNN options: {sorted(unknown)}")
        opts.update(config.options)
        down, up = tuple(opts["down_channels"]), tuple(opts["up_channels"])
        if len(down) != len(up):
            raise ValueError("down_channels and up_channels must have the same length")
        self.stem = _conv_bn_relu(config.in_channels, int(opts["stem_channels"]))
        downs, c = [], int(opts["stem_channels"])
        for ch in down:
            downs.append(Down(c, ch))
            c = ch
        self.down = nn.Sequential(*downs)
        self.dense = nn.Sequential(
            *(
                DenseBlock(c, int(opts["growth"]), int(opts["dense_layers"]))
                for _ in range(int(opts["dense_blocks"]))
            )
        )
        ups = []
        for ch in up:
            ups.append(Up(c, ch))
            c = ch
        self.up = nn.Sequential(*ups)
        self.heads = nn.ModuleList(nn.Conv2d(c, 1, 1) for _ in MAP_NAMES)
        self.downsample = 2 ** len(down)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        _check_input(x, self.config, self.downsample)
        x = self.up(self.dense(self.down(self.stem(x))))
        return tuple(head(x) for head in self.heads)


# --------------------------------------------------------------------------------------------
# Baselines
# --------------------------------------------------------------------------------------------


class GGCNN2(GraspNet):
    """GG-CNN2 (Morrison et al., IJRR 2019): 11x11 and 5x5 convs, two max-pools, two dilated
    5x5 convs (dilation 2 and 4), two stride-2 transposed convs, 1x1 heads; no batch norm.
    Filter sizes 16, 16, 32, 16 as published; ~66 k parameters.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        f = tuple(config.options.get("filter_sizes", (16, 16, 32, 16)))
        d1, d2 = tuple(config.options.get("dilations", (2, 4)))
        self.features = nn.Sequential(
            nn.Conv2d(config.in_channels, f[0], 11, padding=5),
            nn.ReLU(inplace=True),
            nn.Conv2d(f[0], f[0], 5, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            nn.Conv2d(f[0], f[1], 5, padding=2),
            nn.ReLU(inplace=True),
            nn.Conv2d(f[1], f[1], 5, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            nn.Conv2d(f[1], f[2], 5, dilation=d1, padding=2 * d1),
            nn.ReLU(inplace=True),
            nn.Conv2d(f[2], f[2], 5, dilation=d2, padding=2 * d2),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(f[2], f[3], 3, stride=2, padding=1, output_padding=1),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(f[3], f[3], 3, stride=2, padding=1, output_padding=1),
            nn.ReLU(inplace=True),
        )
        self.heads = nn.ModuleList(nn.Conv2d(f[3], 1, 1) for _ in MAP_NAMES)
        for m in self.modules():
            if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
                nn.init.xavier_uniform_(m.weight)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        _check_input(x, self.config, 4)
        x = self.features(x)
        return tuple(head(x) for head in self.heads)


class _ResidualBlock(nn.Module):
    def __init__(self, c: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c, c, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, c, 3, padding=1)
        self.bn2 = nn.BatchNorm2d(c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return x + self.bn2(self.conv2(y))


class GRConvNet(GraspNet):
    """GR-ConvNet (Kumra et al., IROS 2020): 9x9 conv, two stride-2 4x4 convs, five residual
    blocks, three transposed convs, 2x2 heads; batch norm; 32 base channels, dropout 0.1 on
    the heads as published.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        c = int(config.options.get("channels", 32))
        p = float(config.options.get("dropout", 0.1))
        self.conv1 = nn.Conv2d(config.in_channels, c, 9, padding=4)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, 2 * c, 4, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(2 * c)
        self.conv3 = nn.Conv2d(2 * c, 4 * c, 4, stride=2, padding=1)
        self.bn3 = nn.BatchNorm2d(4 * c)
        self.res = nn.Sequential(*(_ResidualBlock(4 * c) for _ in range(5)))
        self.conv4 = nn.ConvTranspose2d(4 * c, 2 * c, 4, stride=2, padding=1, output_padding=1)
        self.bn4 = nn.BatchNorm2d(2 * c)
        self.conv5 = nn.ConvTranspose2d(2 * c, c, 4, stride=2, padding=2, output_padding=1)
        self.bn5 = nn.BatchNorm2d(c)
        self.conv6 = nn.ConvTranspose2d(c, c, 9, padding=4)
        self.dropout = nn.Dropout(p)
        self.heads = nn.ModuleList(nn.Conv2d(c, 1, 2) for _ in MAP_NAMES)
        for m in self.modules():
            if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
                nn.init.xavier_uniform_(m.weight)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        _check_input(x, self.config, 4)
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = F.relu(self.bn3(self.conv3(x)))
        x = self.res(x)
        x = F.relu(self.bn4(self.conv4(x)))
        x = F.relu(self.bn5(self.conv5(x)))
        x = self.dropout(self.conv6(x))
        return tuple(head(x) for head in self.heads)


def _check_input(x: torch.Tensor, config: ModelConfig, multiple: int) -> None:
    # Shape checks are Python-level only: they vanish from traced/exported graphs.
    if torch.jit.is_tracing() or torch.onnx.is_in_onnx_export():
        return
    if x.ndim != 4 or x.shape[1] != config.in_channels:
        raise ValueError(
            f"{config.name} ({config.modality}) expects (N, {config.in_channels}, H, W), "
            f"got {tuple(x.shape)}"
        )
    if x.shape[2] % multiple or x.shape[3] % multiple:
        raise ValueError(
            f"{config.name} needs H and W divisible by {multiple}, got {tuple(x.shape)}"
        )


# --------------------------------------------------------------------------------------------
# Registry and checkpoints
# --------------------------------------------------------------------------------------------

REGISTRY: dict[str, Callable[[ModelConfig], GraspNet]] = {
    "des_lgcnn": DESLGCNN,
    "ggcnn2": GGCNN2,
    "grconvnet": GRConvNet,
}


def build_model(config: ModelConfig) -> GraspNet:
    """Instantiate the network named by ``config.name``."""
    try:
        factory = REGISTRY[config.name]
    except KeyError:
        raise ValueError(
            f"unknown network '{config.name}' (known: {', '.join(REGISTRY)})"
        ) from None
    input_channels(config.modality)  # validates the modality
    if config.input_size <= 0 or config.input_size % 8:
        raise ValueError(f"input_size must be a positive multiple of 8, got {config.input_size}")
    if config.width_scale_px <= 0:
        raise ValueError("width_scale_px must be positive")
    return factory(config)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def save_checkpoint(path: str | Path, model: GraspNet, extra: dict[str, Any] | None = None) -> None:
    """Write ``{'format', 'config', 'state_dict', **extra}``; only tensors and plain data."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": model.config.to_dict(),
        "state_dict": model.state_dict(),
    }
    payload.update(extra or {})
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_checkpoint(path: str | Path) -> tuple[GraspNet, dict[str, Any]]:
    """Rebuild a model from a checkpoint (``weights_only=True``); returns (model, payload)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    model = build_model(ModelConfig.from_dict(payload["config"]))
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return model, payload
