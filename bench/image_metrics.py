"""
Image error of a render against a reference render, in numpy: SSIM and PSNR of colour,
silhouette IoU, and mean depth error.

SSIM follows Wang et al., "Image quality assessment: from error visibility to structural
similarity", IEEE TIP 13(4), 2004: an 11×11 Gaussian window of σ = 1.5 on luminance in 0..1,
K1 = 0.01, K2 = 0.03.
"""

import numpy as np

__all__ = ["ssim", "near_covered", "psnr", "silhouette_iou", "mean_depth_error", "compare"]


def _gaussian_filter(image, sigma=1.5, radius=5):
    x = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(image, radius, mode="reflect")
    rows = sum(kernel[i] * padded[i:i + image.shape[0], :] for i in range(len(kernel)))
    return sum(kernel[i] * rows[:, i:i + image.shape[1]] for i in range(len(kernel)))


def luminance(rgb):
    """Rec. 709 luma of sRGB values in 0..1; shape (h, w)."""
    return rgb[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def ssim(a, b, where=None):
    """Mean SSIM of two images (h, w, >=3) with values in 0..1; over the pixels `where`
    (bool, (h, w)) is True, or all of them."""
    x, y = luminance(a.astype(np.float64)), luminance(b.astype(np.float64))
    c1, c2 = 0.01**2, 0.03**2
    mx, my = _gaussian_filter(x), _gaussian_filter(y)
    sxx = _gaussian_filter(x * x) - mx * mx
    syy = _gaussian_filter(y * y) - my * my
    sxy = _gaussian_filter(x * y) - mx * my
    index = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return float(index.mean() if where is None else index[where].mean())


def near_covered(alpha_a, alpha_b, radius=5):
    """The pixels within `radius` px (SSIM's window) of one covered (alpha > 0) in either
    image: where a picture of a molecule differs, without the empty film around it."""
    covered = (alpha_a > 0) | (alpha_b > 0)
    near = covered.copy()
    for axis in (0, 1):
        grown = near.copy()
        for step in range(1, radius + 1):
            grown |= np.roll(near, step, axis) | np.roll(near, -step, axis)
        near = grown
    return near


def psnr(a, b):
    """PSNR in dB of the RGB channels (values in 0..1); inf for identical images."""
    mse = float(np.mean((a[..., :3].astype(np.float64) - b[..., :3]) ** 2))
    return float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))


def silhouette_iou(alpha_a, alpha_b):
    """Intersection over union of the covered pixels: alpha ≥ 0.5, so that a supersampled
    image's edge pixels count where most of their samples are covered."""
    a, b = alpha_a >= 0.5, alpha_b >= 0.5
    union = (a | b).sum()
    return 1.0 if union == 0 else float((a & b).sum() / union)


def mean_depth_error(depth_a, depth_b):
    """Mean absolute depth difference over pixels covered in both (finite depths), in the
    depths' unit."""
    both = np.isfinite(depth_a) & np.isfinite(depth_b)
    return float(np.abs(depth_a[both] - depth_b[both]).mean()) if both.any() else 0.0


def compare(image, reference, depth=None, reference_depth=None):
    """All metrics of an RGBA image (h, w, 4; 0..1) against a reference, as a dict."""
    result = {"ssim": ssim(image, reference), "psnr": psnr(image, reference),
              "silhouette_iou": silhouette_iou(image[..., 3], reference[..., 3])}
    if depth is not None:
        result["depth_error_A"] = mean_depth_error(depth, reference_depth)
    return result
