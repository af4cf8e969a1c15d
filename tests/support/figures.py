"""A PNG written by matplotlib checked to be a picture (of a size, not blank)."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np


def check_png(path, *, size=None, min_ink: float = 0.01):
    """Decode a PNG written by matplotlib and check it is a picture: RGB(A), of ``size`` (width, height) in
    pixels when given (to a pixel), and not blank (at least ``min_ink`` of its pixels differ from the
    background, its most common colour). No pixel is compared with a reference: fonts and anti-aliasing
    differ between machines."""
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4), img.shape
    if size is not None:
        w, h = size
        assert abs(img.shape[1] - w) <= 1 and abs(img.shape[0] - h) <= 1, (img.shape, w, h)
    rgb = np.round(img[..., :3] * 255).astype(np.uint32).reshape(-1, 3)
    # one integer per colour (np.unique(axis=0) sorts the rows lexicographically: 25 times slower)
    _, counts = np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2], return_counts=True)
    ink = 1.0 - counts.max() / len(rgb)
    assert ink >= min_ink, f"{path}: only {ink:.2%} of the pixels are not the background"
    return img
