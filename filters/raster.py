"""Small pictures of a mesh without a graphics library: a numpy z-buffer rasteriser and a PNG encoder.

The batch report shows one thumbnail per scan. matplotlib's 3D axes sort
triangles instead of depth-testing them and take seconds for 100K faces;
here each triangle is sampled on a barycentric grid finer than a pixel and
the nearest sample wins each pixel, in a few vectorised numpy passes.
"""

import struct
import zlib

import numpy as np

__all__ = ["view_frame", "render", "png_bytes"]


def view_frame(V, *, tilt_deg=30.0, normals=None):
    """A camera frame looking at the mesh's widest side: ``(center, R)`` with rows x (right), y (up), z (to the viewer).

    The axes are the principal axes of the vertices (largest first); z is the
    smallest one, turned towards the side most vertex normals face, then the
    frame is tilted by ``tilt_deg`` about x so that relief shows.
    """
    V = np.asarray(V, dtype=np.float64)
    center = V.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((V - center).T) + 1e-30 * np.eye(3))
    x, y, z = vecs[:, 2], vecs[:, 1], vecs[:, 0]
    if normals is not None and np.sum(np.asarray(normals) @ z) < 0:
        z, y = -z, -y                            # keep a right-handed frame
    if np.dot(np.cross(x, y), z) < 0:
        y = -y
    t = np.radians(tilt_deg)
    R = np.vstack([x, np.cos(t) * y + np.sin(t) * z, -np.sin(t) * y + np.cos(t) * z])
    return center, R


def render(V, F, colors, *, width=192, height=144, normals=None, tilt_deg=30.0, max_steps=64):
    """Rasterise a mesh with flat shading: an (height, width, 4) uint8 RGBA image, background transparent.

    Parameters
    ----------
    V : (n, 3) float ndarray
    F : (m, 3) int ndarray
    colors : (n, 3) or (n, 4) uint8 ndarray
        Per-vertex colour; each pixel takes the colour of the nearest corner of its triangle.
    width, height : int
        Image size in pixels.
    normals : (n, 3) float ndarray, default=None
        Vertex normals, used only to choose the side the camera looks at.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    colors = np.asarray(colors)[:, :3].astype(np.float64)
    center, R = view_frame(V, tilt_deg=tilt_deg, normals=normals)
    P = (V - center) @ R.T
    lo, hi = P[:, :2].min(axis=0), P[:, :2].max(axis=0)
    scale = 0.92 * min(width / max(hi[0] - lo[0], 1e-12), height / max(hi[1] - lo[1], 1e-12))
    px = (P[:, 0] - (lo[0] + hi[0]) / 2) * scale + width / 2
    py = ((lo[1] + hi[1]) / 2 - P[:, 1]) * scale + height / 2
    T = np.stack([np.column_stack([px, py, P[:, 2]])[F[:, k]] for k in range(3)], axis=1)   # (m, 3 corners, 3)
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    n[:, 1] *= -1                                # pixel y points down
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    light = np.array([0.35, 0.45, 0.82]) / np.linalg.norm([0.35, 0.45, 0.82])
    shade = 0.3 + 0.7 * np.abs(n @ light)        # two-sided: open surfaces show their back too
    edge = np.max(np.linalg.norm(T[:, [1, 2, 0], :2] - T[:, :, :2], axis=2), axis=1)
    steps = np.clip(np.ceil(edge * 1.5), 1, max_steps).astype(np.int64)
    pix_all, depth_all, rgb_all = [], [], []
    for k in np.unique(steps):                   # one barycentric grid per subdivision count
        idx = np.flatnonzero(steps == k)
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = i + j <= k
        W = np.column_stack([i[keep], j[keep], k - i[keep] - j[keep]]) / k     # (s, 3)
        pts = np.einsum("sc,mcd->msd", W, T[idx])                              # (m, s, 3)
        ix, iy = np.floor(pts[..., 0]).astype(np.int64), np.floor(pts[..., 1]).astype(np.int64)
        inside = (ix >= 0) & (ix < width) & (iy >= 0) & (iy < height)
        corner = F[idx][:, np.argmax(W, axis=1)]                               # (m, s) nearest corner
        rgb = colors[corner] * shade[idx][:, None, None]
        pix_all.append((iy * width + ix)[inside])
        depth_all.append(pts[..., 2][inside])
        rgb_all.append(rgb[inside])
    pix, depth, rgb = np.concatenate(pix_all), np.concatenate(depth_all), np.concatenate(rgb_all)
    order = np.lexsort((-depth, pix))            # per pixel, the sample nearest the viewer first
    first = order[np.unique(pix[order], return_index=True)[1]]
    image = np.zeros((height * width, 4), dtype=np.uint8)
    image[pix[first], :3] = np.clip(np.round(rgb[first]), 0, 255).astype(np.uint8)
    image[pix[first], 3] = 255
    return image.reshape(height, width, 4)


def png_bytes(rgba):
    """Encode an (h, w, 4) uint8 image as PNG (8-bit RGBA, no filter, zlib level 6)."""
    rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
    h, w = rgba.shape[:2]
    raw = np.hstack([np.zeros((h, 1), np.uint8), rgba.reshape(h, w * 4)]).tobytes()   # filter byte 0 per row

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
