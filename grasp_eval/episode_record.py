"""What `grasp_scenario run --record DIR` writes: the wrist-camera video and the Fig. 11 analogue.

- ``wrist_camera.mp4`` (and ``gdc_debug.mp4`` when GDC publishes its debug image): frames as they
  arrive, written as they come so memory stays flat. When no MP4 encoder is available the frames
  go to ``wrist_camera_strip.png`` instead (every n-th frame, side by side, at quarter size).
- ``trajectory.png``: the EE reference (each plan's waypoints in its own colour, as in the
  paper's Fig. 11a-c) against the actual EE and the target's true grasp point, per axis of
  arm_base_link over sim time, and the four hip heights (Fig. 11d-e).
- ``episode.json``: the EpisodeResult with its full trace.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np


class FrameSink:
    """MP4 writer that falls back to a PNG strip (every ``strip_every``-th frame)."""

    def __init__(self, path: Path, fps: float, strip_every: int = 15, strip_max: int = 16) -> None:
        self.path = Path(path)
        self.fps = float(fps)
        self.strip_every = max(1, int(strip_every))
        self.strip_max = int(strip_max)
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._strip: list[np.ndarray] = []
        self._size: tuple[int, int] | None = None
        self.mp4_ok: bool | None = None

    def add(self, rgb: np.ndarray) -> None:
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) RGB frame, got {rgb.shape}")
        h, w = rgb.shape[:2]
        if self._size is None:
            self._size = (w, h)
            writer = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h)
            )
            self.mp4_ok = bool(writer.isOpened())
            self._writer = writer if self.mp4_ok else None
        if (w, h) != self._size:  # a resized stream: scale to the first size
            rgb = cv2.resize(rgb, self._size, interpolation=cv2.INTER_AREA)
        if self._writer is not None:
            self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        if self.frames % self.strip_every == 0 and len(self._strip) < self.strip_max:
            self._strip.append(cv2.resize(rgb, (self._size[0] // 4, self._size[1] // 4)))
        self.frames += 1

    def close(self) -> list[Path]:
        """Finish the files; returns the paths written."""
        written: list[Path] = []
        if self._writer is not None:
            self._writer.release()
            written.append(self.path)
        if self._strip and not self.mp4_ok:
            strip = self.path.with_name(self.path.stem + "_strip.png")
            cv2.imwrite(str(strip), cv2.cvtColor(np.hstack(self._strip), cv2.COLOR_RGB2BGR))
            written.append(strip)
        return written


def plot_episode(result, path: Path) -> Path:
    """The Fig. 11 analogue of one episode (``result``: EpisodeResult)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trace
    t = np.asarray(tr.get("t", []))
    ee = np.asarray(tr.get("ee", [])).reshape(-1, 3)
    target = np.asarray(tr.get("target", [])).reshape(-1, 3)
    hips = np.asarray(tr.get("hip_z", [])).reshape(len(t), -1) if len(t) else np.zeros((0, 4))
    base = np.asarray(tr.get("base", [])).reshape(-1, 3)  # x, y, yaw (world, ground truth)
    walked = len(base) > 1 and float(np.ptp(base[:, :2], axis=0).max()) > 0.05
    if walked:  # issue 18: the base's path beside the Fig. 11 panels
        fig = plt.figure(figsize=(15, 11))
        grid = fig.add_gridspec(4, 2, width_ratios=(3, 2))
        axes = [fig.add_subplot(grid[0, 0])]
        axes += [fig.add_subplot(grid[k, 0], sharex=axes[0]) for k in range(1, 4)]
        _plot_base(fig.add_subplot(grid[:, 1]), base, t, tr)
    else:
        fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    colours = plt.cm.viridis(np.linspace(0, 1, max(len(tr.get("plans", [])), 1)))
    for i, ax in enumerate(axes[:3]):
        for j, plan in enumerate(tr.get("plans", [])):
            pts = np.asarray(plan["ee"]).reshape(-1, 3)
            ax.plot(
                plan["t"],
                pts[:, i],
                color=colours[j],
                lw=0.8,
                alpha=0.7,
                label="plans (reference)" if j == 0 else None,
            )
        if len(t):
            ax.plot(t, ee[:, i], color="tab:blue", lw=1.6, label="EE actual")
            if len(target) == len(t):
                ax.plot(
                    t, target[:, i], "--", color="tab:green", lw=1.2, label="target grasp point"
                )
        ax.set_ylabel(f"{'xyz'[i]} in arm_base_link (m)")
        ax.grid(alpha=0.3)
    for name, ts in tr.get("phase_times", []):
        for ax in axes:
            ax.axvline(ts, color="grey", lw=0.6, ls=":")
        axes[0].annotate(
            name,
            (ts, 1.0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            rotation=90,
            va="top",
            ha="right",
        )
    axes[0].legend(loc="lower left", fontsize=8)
    for k in range(hips.shape[1]):
        axes[3].plot(t, hips[:, k], lw=1.2, label=f"hip {k}")
    axes[3].set_ylabel("hip height (m)")
    axes[3].set_xlabel("sim time (s)")
    axes[3].grid(alpha=0.3)
    if hips.shape[1]:
        axes[3].legend(fontsize=8, ncol=4)
    vis = result.visibility
    fig.suptitle(
        f"{result.scenario} seed {result.seed}: {'success' if result.success else 'failure'} "
        f"({result.outcome}), visibility {vis:.2f}"
        if math.isfinite(vis)
        else "",
        fontsize=11,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def _plot_base(ax, base: np.ndarray, t: np.ndarray, tr: dict) -> None:
    """Top view of the base's path (world, ground truth), the crawl's sway included, the
    heading every 3 s, and where the target was when each phase began."""
    ax.plot(base[:, 0], base[:, 1], color="tab:blue", lw=1.0, label="base origin (ground truth)")
    step = max(1, int(round(3.0 / max(float(np.median(np.diff(t))), 1e-3)))) if len(t) > 1 else 1
    for x, y, yaw in base[::step]:
        ax.arrow(
            x,
            y,
            0.12 * np.cos(yaw),
            0.12 * np.sin(yaw),
            width=0.004,
            color="tab:blue",
            alpha=0.6,
            length_includes_head=True,
        )
    ax.plot(*base[0, :2], "ko", label="start")
    ax.plot(*base[-1, :2], "ks", label="end")
    target = tr.get("target_world")
    if target:
        tw = np.asarray(target).reshape(-1, 3)
        ax.plot(tw[:, 0], tw[:, 1], color="tab:green", lw=1.4, label="bag (ground truth)")
        ax.plot(*tw[0, :2], "o", color="tab:green")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title("base trajectory", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def write_episode(result, out_dir: Path) -> list[Path]:
    """``episode.json`` and ``trajectory.png`` of ``result`` in ``out_dir``."""
    from dataclasses import asdict

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = out_dir / "episode.json"
    data.write_text(json.dumps(asdict(result), indent=1))
    return [data, plot_episode(result, out_dir / "trajectory.png")]
