"""Generate the camouflage texture of the supply bag (models/robot/textures/camo.png).

Deterministic (seed 7): smoothed noise thresholded into four woodland colours.
Run: .venv/bin/python scripts/make_camo_texture.py
"""

from pathlib import Path

import cv2
import numpy as np

COLOURS = np.array([[74, 83, 51], [107, 112, 66], [56, 48, 36], [30, 36, 28]], np.uint8)


def main(size: int = 256, seed: int = 7) -> None:
    rng = np.random.default_rng(seed)
    field = np.zeros((size, size), np.float32)
    for scale, weight in ((8, 1.0), (16, 0.5), (32, 0.25)):
        noise = rng.normal(size=(scale, scale)).astype(np.float32)
        field += weight * cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC)
    levels = np.quantile(field, [0.35, 0.6, 0.82])
    idx = np.digitize(field, levels)
    out = Path(__file__).resolve().parents[1] / "models" / "robot" / "textures" / "camo.png"
    cv2.imwrite(str(out), cv2.cvtColor(COLOURS[idx], cv2.COLOR_RGB2BGR))
    print(out)


if __name__ == "__main__":
    main()
