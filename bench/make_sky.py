"""Write the built-in scenes' small procedural sky: a lat-long map (Mitsuba's envmap layout,
tracer.environment) of a blue sky brightening to the horizon, a dim ground, and a sun.

  python bench/make_sky.py tracer/scenes/sky.exr [--width 64] [--sun-elevation 35]

Half-float EXR (zip): 64x32 texels are ~6 KB. The sun is a disk of 2.5 degrees radius at the
given elevation and azimuth u = 0.3 (before the scene's rotate), radiance SUN_RADIANCE, a few
texels wide so it stays sampleable at this resolution; its power outweighs the sky's ~10x."""
import argparse
import math

import numpy as np
import OpenImageIO as oiio

SKY_ZENITH = np.array([0.25, 0.45, 1.0])
SKY_HORIZON = np.array([1.1, 1.2, 1.3])
GROUND = np.array([0.18, 0.15, 0.12])
SUN_RADIANCE = np.array([900.0, 820.0, 700.0])
SUN_RADIUS_DEG = 2.5


def sky(width: int, sun_elevation: float, sun_u: float = 0.3) -> np.ndarray:
    h = width // 2
    v = np.arange(h) / (h - 1)  # texel rows at v = j / (H - 1): theta = pi v
    u = (np.arange(width) + 0.5) / width
    theta = np.pi * v[:, None] * np.ones((1, width))
    phi = 2 * np.pi * u[None, :] * np.ones((h, 1))
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)
    up = np.clip(d[..., 1], 0.0, 1.0)[..., None]
    t = np.sqrt(up)
    img = np.where(d[..., 1:2] >= 0.0, SKY_HORIZON * (1 - t) + SKY_ZENITH * t, GROUND)
    e, p = math.radians(sun_elevation), 2 * math.pi * sun_u
    s = np.array([math.cos(e) * math.sin(p), math.sin(e), -math.cos(e) * math.cos(p)])
    angle = np.degrees(np.arccos(np.clip(d @ s, -1, 1)))
    # A sun a few texels wide at 64x32 (5.6 degrees a texel): a soft disk of SUN_RADIUS_DEG.
    weight = np.clip(1.0 - angle / (SUN_RADIUS_DEG + 360.0 / width), 0.0, 1.0) ** 2
    return img + weight[..., None] * SUN_RADIANCE


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--sun-elevation", type=float, default=35.0)
    a = ap.parse_args()
    img = np.ascontiguousarray(sky(a.width, a.sun_elevation), dtype=np.float16)
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], 3, "half")
    spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(a.out)
    out.open(a.out, spec)
    out.write_image(img)
    out.close()


if __name__ == "__main__":
    main()
