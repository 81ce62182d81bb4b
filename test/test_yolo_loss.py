"""YOLOv5 loss: CIoU, anchor-ratio assignment with neighbour cells, and that it trains."""

from __future__ import annotations

import torch

from des_lgcnn_grasp.yolo.loss import YoloLoss, bbox_ciou
from des_lgcnn_grasp.yolo.model import YoloConfig, YoloV5


def test_ciou_hand_cases():
    a = torch.tensor([[10.0, 10.0, 4.0, 2.0]])
    assert torch.allclose(bbox_ciou(a, a), torch.ones(1), atol=1e-6)
    # Same shape, shifted by half its width: IoU 1/3, centre term 1 / (6^2 + 2^2).
    b = torch.tensor([[12.0, 10.0, 4.0, 2.0]])
    assert torch.allclose(bbox_ciou(a, b), torch.tensor([1 / 3 - 4 / 40]), atol=1e-6)
    far = torch.tensor([[100.0, 100.0, 4.0, 2.0]])
    assert bbox_ciou(a, far).item() < 0  # disjoint -> negative (distance penalty)


def _model(size: int = 64, nc: int = 3) -> YoloV5:
    torch.manual_seed(0)
    return YoloV5(YoloConfig(num_classes=nc, input_size=size))


def test_assignment_uses_matching_anchors_and_neighbour_cells():
    model = _model(size=64).train()
    loss = YoloLoss(model)
    raw = model(torch.zeros(1, 3, 64, 64))
    # 12x28 px box centred at (21, 21): stride 8 -> grid (2.625, 2.625), cell (2, 2).
    targets = torch.tensor([[0, 1, 21 / 64, 21 / 64, 12 / 64, 28 / 64]])
    level0 = loss.build_targets(raw, targets)[0]
    (img, anchor, gj, gi), box, anchors, cls = level0
    # Stride-8 anchors 10x13, 16x30, 33x23: all within ratio 4 of 12x28 except none -> 3.
    cells = sorted(set(zip(gj.tolist(), gi.tolist(), strict=True)))
    # Fractional part 0.625 > 0.5 -> the right and lower neighbours join (not left/up).
    assert cells == [(2, 2), (2, 3), (3, 2)]
    assert set(anchor.tolist()) == {0, 1, 2}
    assert torch.all(cls == 1) and torch.all(img == 0)
    # Cell-relative centre within the -0.5..1.5 range the decode can reach.
    assert torch.all((box[:, :2] > -0.5) & (box[:, :2] < 1.5))
    # The stride-32 anchors (>= 116 px) are more than 4x larger: no assignment there.
    assert loss.build_targets(raw, targets)[2][0][0].numel() == 0


def test_loss_decreases_on_a_tiny_batch():
    model = _model(size=64, nc=2).train()
    loss_fn = YoloLoss(model)
    images = torch.rand(2, 3, 64, 64)
    targets = torch.tensor(
        [[0, 0, 0.3, 0.4, 0.3, 0.4], [0, 1, 0.7, 0.7, 0.2, 0.2], [1, 1, 0.5, 0.5, 0.6, 0.5]]
    )
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    history = []
    for _ in range(25):
        loss, parts = loss_fn(model(images), targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
        history.append(loss.item())
        assert parts.shape == (3,) and torch.all(parts >= 0)
    assert history[-1] < 0.6 * history[0]


def test_no_targets_gives_objectness_loss_only():
    model = _model(size=64).train()
    loss, (lbox, lobj, lcls) = YoloLoss(model)(model(torch.rand(1, 3, 64, 64)), torch.zeros(0, 6))
    assert lbox == 0 and lcls == 0 and lobj > 0 and torch.isfinite(loss)
