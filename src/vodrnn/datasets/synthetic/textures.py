"""Procedural high-contrast textures for the street world (grayscale + alpha).

Every texture is square, ``TEXTURE_SIZE`` texels a side, tiles seamlessly where it
is repeated (noise is made periodic), and is built from the world seed so that
different seeds give different-looking streets.  Layers are named; the renderer
uploads them as one mipmapped texture array.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

TEXTURE_SIZE = 512
N = TEXTURE_SIZE

Tex = NDArray[np.float32]


def periodic_upsample(grid: NDArray[np.float32]) -> Tex:
    """A (c, c) grid repeated periodically and resized to (N, N) texels by bicubic interpolation.

    The values are those of resizing the 3 x 3 tiling of ``grid`` to 3N x 3N (OpenCV's
    INTER_CUBIC) and keeping the middle tile, from a tiling only ``m`` cells wider than one
    period on each side: ``m`` >= 2 (the cubic's reach), a whole number of output texels
    (m N / c), and an output width a multiple of 64, so that every texel goes through the same
    vector loop of the resize with the same source position (c / N is a dyadic fraction for the
    grids here).  A third to a half of the time of the 3 x 3 tiling.
    """
    c = grid.shape[0]
    step = c // math.gcd(c, N)
    m = step * -(-2 // step)
    while ((c + 2 * m) * N // c) % 64:
        m += step
    if m > c:
        m = c  # the 3 x 3 tiling itself
    size, offset = (c + 2 * m) * N // c, m * N // c
    tiled = np.tile(grid, (3, 3))[c - m:2 * c + m, c - m:2 * c + m]
    return cv2.resize(tiled, (size, size), interpolation=cv2.INTER_CUBIC)[offset:offset + N, offset:offset + N]


def _noise(rng: np.random.Generator, cells: int, octaves: int = 4) -> Tex:
    """Periodic value noise in [-1, 1] (sum of octaves, each twice as fine)."""
    out = np.zeros((N, N), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        c = cells * 2 ** o
        out += amp * periodic_upsample(rng.standard_normal((c, c)).astype(np.float32))
        total += amp
        amp *= 0.5
    return out / (total * 1.5)


def _speckle(rng: np.random.Generator, density: float, size: int = 2) -> Tex:
    """Sparse bright/dark specks (gravel, stones) in [-1, 1]."""
    m = np.zeros((N, N), np.float32)
    k = int(density * N * N / (size * size))
    ys, xs = rng.integers(0, N, k), rng.integers(0, N, k)
    m[ys, xs] = rng.choice([-1.0, 1.0], k)
    return cv2.dilate(m, np.ones((size, size), np.uint8)) + cv2.erode(m, np.ones((size, size), np.uint8))


def asphalt(rng: np.random.Generator) -> Tex:
    """Road asphalt, (N, N) luminance in about [0, 1]: stains, grain, specks, patches and cracks."""
    # Stains at metre scale, aggregate grain at centimetre scale (the near road is where real
    # KITTI frames get many of their large-flow features).
    base = 0.36 + 0.06 * _noise(rng, 4) + 0.10 * _noise(rng, 96, 2)
    base += 0.18 * _speckle(rng, 0.05, 2)
    # Wear: patched repairs and cracks.
    for _ in range(rng.integers(2, 5)):
        x, y, w, h = rng.integers(0, N, 2).tolist() + rng.integers(40, 160, 2).tolist()
        cv2.rectangle(base, (x, y), (x + w, y + h), float(rng.uniform(0.22, 0.30)), -1)
    for _ in range(rng.integers(4, 9)):
        pts = np.cumsum(rng.normal(0, 12, (12, 2)), axis=0) + rng.integers(0, N, 2)
        cv2.polylines(base, [pts.astype(np.int32)], False, 0.12, 2)
    return base


def marking(rng: np.random.Generator) -> Tex:
    """Lane-marking paint, (N, N) luminance: near white, worn by dark specks."""
    return 0.85 + 0.06 * _noise(rng, 16) - 0.25 * np.maximum(_speckle(rng, 0.01, 3), 0)


def pavement(rng: np.random.Generator) -> Tex:
    """Concrete pavers, 25 cm a side (the texture spans 4 m), each its own shade, dark joints."""
    img = 0.55 + 0.04 * _noise(rng, 8) + 0.05 * _noise(rng, 64, 2)
    pavers = 16
    step = N // pavers
    shades = rng.uniform(-0.1, 0.1, (pavers, pavers)).astype(np.float32)
    img += np.kron(shades, np.ones((step, step), np.float32))
    for i in range(0, N, step):
        img[i:i + 2, :] -= 0.14
        img[:, i:i + 2] -= 0.14
    return img


def kerb(rng: np.random.Generator) -> Tex:
    """Kerb stones, (N, N) luminance: light concrete, four dark joints."""
    img = 0.7 + 0.05 * _noise(rng, 16)
    for i in range(0, N, N // 4):
        img[:, i:i + 4] = 0.35
    return img


def grass(rng: np.random.Generator) -> Tex:
    """Mown verge grass, (N, N) luminance: patches, tufts and their shadows, bright blades."""
    # Mown verge grass (6 m a tile): patches at metre scale, tufts and their shadows at 5-10 cm
    # and bright blades; in real KITTI frames the near verge is dense with strong corners.
    return (0.40 + 0.10 * _noise(rng, 8) + 0.16 * _noise(rng, 48, 2) + 0.12 * _noise(rng, 128, 2)
            + 0.14 * _speckle(rng, 0.10, 2))


def gravel(rng: np.random.Generator) -> Tex:
    """Gravel, (N, N) luminance: noise and coarse specks."""
    return 0.5 + 0.08 * _noise(rng, 4) + 0.08 * _noise(rng, 64, 2) + 0.22 * _speckle(rng, 0.10, 3)


def _windows(img: Tex, rng: np.random.Generator, cols: int, rows: int, y0: int, wall: float) -> None:
    cw, rh = N // cols, (N - y0) // rows
    ww, wh = int(cw * rng.uniform(0.4, 0.65)), int(rh * rng.uniform(0.45, 0.65))
    frame = float(np.clip(wall + rng.choice([-0.35, 0.3]), 0.05, 0.95))
    for r in range(rows):
        for c in range(cols):
            x = c * cw + (cw - ww) // 2
            y = y0 + r * rh + (rh - wh) // 2
            glass = float(rng.uniform(0.05, 0.35))
            cv2.rectangle(img, (x - 6, y - 6), (x + ww + 6, y + wh + 6), frame, -1)
            cv2.rectangle(img, (x, y), (x + ww, y + wh), glass, -1)
            if rng.random() < 0.5:   # mullions
                cv2.line(img, (x + ww // 2, y), (x + ww // 2, y + wh), frame, 4)
                cv2.line(img, (x, y + wh // 3), (x + ww, y + wh // 3), frame, 4)
            if rng.random() < 0.35:  # curtain or blind
                cv2.rectangle(img, (x, y), (x + ww, y + int(wh * rng.uniform(0.2, 0.8))),
                              float(rng.uniform(0.6, 0.9)), -1)
            cv2.rectangle(img, (x - 10, y + wh + 6), (x + ww + 10, y + wh + 16), 0.9, -1)  # sill


def facade(rng: np.random.Generator) -> Tex:
    """Plaster or brick wall with a grid of windows; the texture spans 12 m x 12 m."""
    wall = float(rng.uniform(0.35, 0.85))
    # Weathered plaster: stains at metre scale and grain at centimetre scale, so that a wall
    # seen from a few metres still has texture to track.
    img = wall + 0.06 * _noise(rng, 8) + 0.07 * _noise(rng, 96, 2) + 0.06 * _speckle(rng, 0.02, 2)
    img += 0.2 * _speckle(rng, 0.003, 4)  # dirt, chipped plaster, wall plugs: sparse strong spots
    if rng.random() < 0.3:  # brick courses (kept rare: their regular corners make ambiguous matches)
        bh = 8
        for i, y in enumerate(range(0, N, bh)):
            img[y:y + 2, :] -= 0.08
            off = (i % 2) * 12
            for x in range(off, N, 24):
                img[y:y + bh, x:x + 2] -= 0.08
                img[y + 2:y + bh, x + 2:x + 24] += float(rng.normal(0.0, 0.05))  # brick-to-brick shade
        img += 0.06 * _noise(rng, 64, 1)
    _windows(img, rng, cols=int(rng.choice([4, 4, 6])), rows=4, y0=0, wall=wall)
    for y in range(0, N, N // 4):  # floor bands
        if rng.random() < 0.5:
            img[y:y + 6, :] = wall - 0.2
    return img


def shopfront(rng: np.random.Generator) -> Tex:
    """Ground-floor shop: big windows, door, a sign band with lettering (12 m x 4 m -> 512 x 512)."""
    img = float(rng.uniform(0.2, 0.8)) + 0.04 * _noise(rng, 16)
    band = float(rng.uniform(0.05, 0.95))
    cv2.rectangle(img, (0, 20), (N, 110), band, -1)
    text = "".join(rng.choice(list("ABCDEFGHKLMNOPRSTUWZ"), 6))
    cv2.putText(img, text, (20, 95), cv2.FONT_HERSHEY_DUPLEX, 2.6, 1.0 - band, 6, cv2.LINE_AA)
    x = 10
    while x < N - 60:
        w = int(rng.integers(70, 170))
        cv2.rectangle(img, (x, 150), (min(x + w, N - 10), N - 20), float(rng.uniform(0.05, 0.4)), -1)
        for _ in range(rng.integers(2, 6)):  # goods/posters behind the glass
            px, py = x + int(rng.integers(0, w)), int(rng.integers(170, N - 60))
            cv2.rectangle(img, (px, py), (px + 20, py + 30), float(rng.uniform(0.3, 1.0)), -1)
        x += w + int(rng.integers(12, 30))
    return img


def sign(rng: np.random.Generator) -> Tex:
    """Poster/sign board: frame, lettering, simple shapes."""
    bg = float(rng.choice([0.1, 0.9]))
    img = np.full((N, N), bg, np.float32)
    cv2.rectangle(img, (8, 8), (N - 8, N - 8), 1.0 - bg, 14)
    for row in range(4):
        text = "".join(rng.choice(list("ABCDEFGHKLMNOPRSTUWZ0123456789"), 5))
        cv2.putText(img, text, (30, 110 + row * 110), cv2.FONT_HERSHEY_SIMPLEX, 2.4, 1.0 - bg, 7)
    cv2.circle(img, (int(rng.integers(100, 400)), int(rng.integers(100, 400))), 60, 0.5, -1)
    return img


def foliage(rng: np.random.Generator) -> NDArray[np.float32]:
    """Leafy crown: luminance and an alpha mask of leaf clusters (returns 2 channels)."""
    lum = 0.3 + 0.12 * _noise(rng, 32, 3) + 0.15 * _speckle(rng, 0.05, 2)
    blobs = _noise(rng, 16, 3) + 0.5 * _noise(rng, 64, 1)
    yy, xx = np.mgrid[0:N, 0:N] / (N / 2) - 1.0
    shape = 1.0 - (xx ** 2 + yy ** 2)
    alpha = ((blobs + shape) > 0.35).astype(np.float32)
    alpha[:, :4] = alpha[:, -4:] = alpha[:4, :] = alpha[-4:, :] = 0.0
    return np.stack([lum, alpha], axis=-1)


def hedge(rng: np.random.Generator) -> Tex:
    """Hedge leaves, (N, N) luminance: fine noise and specks."""
    return 0.28 + 0.12 * _noise(rng, 32, 3) + 0.18 * _speckle(rng, 0.08, 2)


def treeline(rng: np.random.Generator) -> Tex:
    """Distant woods seen from 35-110 m: dark crowns in clumps, lit edges, gaps and trunks.

    Far trees give real KITTI frames their many small-motion corners near the horizon;
    the clumps are a few texels wide so that they survive the mipmapping at that range.
    """
    crowns = 0.24 + 0.10 * _noise(rng, 12, 3) + 0.16 * (_noise(rng, 48, 2) > 0.15)
    crowns += 0.16 * _speckle(rng, 0.03, 4)
    trunks = cv2.resize(rng.uniform(0, 1, (1, 40)).astype(np.float32), (N, N), interpolation=cv2.INTER_NEAREST)
    crowns[N * 3 // 4:] -= 0.12 * (trunks[N * 3 // 4:] > 0.7)
    return np.clip(crowns, 0.02, 0.98)


def bark(rng: np.random.Generator) -> Tex:
    """Tree bark, (N, N) luminance: vertical stripes."""
    stripes = cv2.resize(rng.standard_normal((1, 64)).astype(np.float32), (N, N))
    return 0.3 + 0.1 * stripes + 0.06 * _noise(rng, 32, 2)


def metal(rng: np.random.Generator) -> Tex:
    """Painted metal of posts, (N, N) luminance: a dark band near the base."""
    img = 0.55 + 0.03 * _noise(rng, 8)
    img[: N // 16] = 0.2  # dark band near the base
    return img


def car_body(rng: np.random.Generator) -> Tex:
    """Car side/front: paint with door seams, dark wheels in the bottom third, lights."""
    paint = float(rng.choice([0.1, 0.25, 0.5, 0.75, 0.9]))
    # Glossy paint mirrors the street: smeared bright (sky) and dark (ground, trees) bands.
    reflection = cv2.resize(_noise(rng, 6, 2)[:: N // 8], (N, N), interpolation=cv2.INTER_LINEAR)
    img = paint + 0.03 * _noise(rng, 8) + 0.25 * reflection * (1.0 - 0.5 * paint)
    for x in (N // 3, 2 * N // 3):
        img[:, x:x + 3] = paint * 0.5
        cv2.rectangle(img, (x - 60, 150), (x - 25, 165), 0.5 * paint + 0.4, -1)  # door handle
    img[120:128, :] = paint * 0.6 + 0.3  # trim strip
    for x in (N // 6, 5 * N // 6):
        cv2.circle(img, (x, N), N // 6, 0.05, -1)
        cv2.circle(img, (x, N), N // 12, 0.6, -1)
    cv2.rectangle(img, (0, 40), (40, 90), 0.95, -1)
    cv2.rectangle(img, (N - 40, 40), (N, 90), 0.35, -1)
    return img


def car_glass(rng: np.random.Generator) -> Tex:
    """Car windows, (N, N) luminance: sky reflected above, street streaks, head rests, pillars."""
    # Dark glass with the sky reflected in its upper part, and pillars.
    img = 0.12 + 0.25 * np.linspace(1.0, 0.0, N, dtype=np.float32)[:, None] + 0.05 * _noise(rng, 4)
    # Reflected street (trees, facades): vertical streaks, and head rests behind the glass.
    streaks = cv2.resize(rng.uniform(-1, 1, (1, 48)).astype(np.float32), (N, N), interpolation=cv2.INTER_NEAREST)
    img += 0.12 * streaks * np.linspace(1.0, 0.2, N, dtype=np.float32)[:, None]
    for x in (N // 6, N // 2, 5 * N // 6):
        cv2.ellipse(img, (x, N), (40, 150), 0, 180, 360, 0.06, -1)
    for x in range(0, N, N // 3):
        img[:, x:x + 16] = 0.45  # pillars
    return img


#: Texture layers, in the order of the texture array.
TEXTURES: dict[str, Callable[[np.random.Generator], NDArray[np.float32]]] = {
    "asphalt": asphalt, "asphalt_worn": asphalt, "marking": marking, "pavement": pavement,
    "kerb": kerb, "grass": grass, "gravel": gravel,
    **{f"facade{i}": facade for i in range(8)},
    **{f"shop{i}": shopfront for i in range(4)},
    **{f"sign{i}": sign for i in range(3)},
    "foliage": foliage, "hedge": hedge, "treeline": treeline, "bark": bark, "metal": metal,
    **{f"car{i}": car_body for i in range(4)},
    "car_glass": car_glass,
}
LAYER: dict[str, int] = {name: i for i, name in enumerate(TEXTURES)}


def make_textures(seed: int) -> NDArray[np.uint8]:
    """All texture layers for world ``seed``: (L, N, N, 2) uint8, luminance and alpha."""
    out = np.empty((len(TEXTURES), N, N, 2), np.uint8)
    for i, (name, fn) in enumerate(TEXTURES.items()):
        img = fn(np.random.default_rng([seed, 7919, i]))
        if img.ndim == 2:
            img = np.stack([img, np.ones_like(img)], axis=-1)
        out[i] = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    return out
