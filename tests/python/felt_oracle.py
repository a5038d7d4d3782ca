#!/usr/bin/env python3
"""What the simulator lets a reconstruction reach: the felt surface and its oracles.

Usage: felt_oracle.py RUN_DIR [TRIAL]

Recomputes, from a run directory's ground truth and resolved config alone (independently of the
simulator's Rust code, docs/simulator.md "The rigid-depth field"), the surface the probe feels:
the rigid boundary's depth below the skin, D_raw = D0 (skin + fat + muscle) off the tumor and the
tumor's top on it (its upper envelope at each pixel centre), seen through
D = smin(G_1.5 mm * D_raw, G_sigma * D_raw): the rigid rounding and the footprint blur
(`world.tissue.footprint_sigma`) joined by the simulator's C1 minimum over 0.2 mm. Heights are
above the muscle's top (the tumor's base), flat skin assumed (the cylinder's sag over a 40 mm ROI
is < 0.7 mm); against the simulator's own depth field the felt height agrees within 0.1 mm.
Prints:

1. the hit fraction of every palpation in the run against the felt height at its contact;
2. the felt-surface oracle: the area centroid error of the felt surface itself (clipped at the
   muscle's top), kept where it stands at least h0 high, against the ground truth's: the best
   any reconstruction that puts the surface where the probe feels it can do (and the same with
   vertical walls at that edge);
3. the deconvolution oracle: the same after a bounded Richardson-Lucy deconvolution of the dense,
   noiseless felt field with the rigid rounding's Gaussian (heights capped at the felt maximum),
   i.e. what undoing the blur could give with perfect data.

Needs NumPy and SciPy (tests/python/requirements.txt).
"""

import csv
import pathlib
import struct
import sys
import tomllib

import numpy as np
from scipy.ndimage import gaussian_filter, map_coordinates

RIGID_SIGMA_M = 0.0015
RIGID_BLEND_M = 0.0002
RES_M = 2e-4
MARGIN_M = 0.015


def read_ply(path):
    """Vertices (n x 3) and triangles of a binary little-endian PLY (double xyz, uint indices)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    nv = nf = 0
    for line in data[:end].decode().splitlines():
        if line.startswith("element vertex"):
            nv = int(line.split()[2])
        elif line.startswith("element face"):
            nf = int(line.split()[2])
    v = np.frombuffer(data[end : end + 24 * nv], dtype="<f8").reshape(nv, 3)
    off, faces = end + 24 * nv, []
    for _ in range(nf):
        k = data[off]
        faces.append(struct.unpack(f"<{k}I", data[off + 1 : off + 1 + 4 * k])[:3])
        off += 1 + 4 * k
    return v, np.array(faces)


def area_sample(v, f, n, seed=0):
    """n points uniform by area on a triangle mesh."""
    rng = np.random.default_rng(seed)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    i = rng.choice(len(f), n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    return (1 - r1)[:, None] * a[i] + (r1 * (1 - r2))[:, None] * b[i] + (r1 * r2)[:, None] * c[i]


class Field:
    """The sharp height field H and the felt one F (m above the muscle's top) on a fine grid."""

    def __init__(self, trial, config):
        layers = config["world"]["layers"]
        sigma = config["world"].get("tissue", {}).get("footprint_sigma", 0.0025)
        floor = -float(layers["muscle"])  # D0 below the muscle's top
        self.gt = area_sample(*read_ply(trial / "ground_truth.ply"), 300_000)
        self.base = self.gt[:, 2].min()
        lo, hi = self.gt[:, :2].min(0) - MARGIN_M, self.gt[:, :2].max(0) + MARGIN_M
        self.x0, self.y0 = lo
        nx, ny = ((hi - lo) / RES_M).astype(int) + 1
        self.sharp = self.raster(*read_ply(trial / "ground_truth.ply"), nx, ny, floor)
        rigid, blurred = (
            gaussian_filter(self.sharp, s / RES_M, mode="nearest", truncate=3.0) for s in (RIGID_SIGMA_M, sigma)
        )
        # The simulator's C1 minimum of the two depths over RIGID_BLEND (`smooth_min`), in heights.
        x = rigid - blurred
        over = np.where(x <= 0, 0.0, np.where(x < RIGID_BLEND_M, x * x / (2 * RIGID_BLEND_M), x - RIGID_BLEND_M / 2))
        self.felt = blurred + over
        self.floor = floor
        xs, ys = self.x0 + (np.arange(nx) + 0.5) * RES_M, self.y0 + (np.arange(ny) + 0.5) * RES_M
        self.xx, self.yy = np.meshgrid(xs, ys)

    def raster(self, v, f, nx, ny, floor):
        """The mesh's highest point over each pixel centre (its upper envelope), `floor` elsewhere."""
        h = np.full((ny, nx), floor)
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        for k in np.flatnonzero(np.abs(det) > 1e-16):  # walls have no plan area
            tri = np.array([a[k], b[k], c[k]])
            i0, j0 = np.floor((tri[:, :2].min(0) - [self.x0, self.y0]) / RES_M - 0.5).astype(int)
            i1, j1 = np.ceil((tri[:, :2].max(0) - [self.x0, self.y0]) / RES_M - 0.5).astype(int)
            ii, jj = np.meshgrid(np.arange(max(i0, 0), min(i1, nx - 1) + 1), np.arange(max(j0, 0), min(j1, ny - 1) + 1))
            x, y = self.x0 + (ii + 0.5) * RES_M, self.y0 + (jj + 0.5) * RES_M
            l1 = ((b[k, 0] - x) * (c[k, 1] - y) - (c[k, 0] - x) * (b[k, 1] - y)) / det[k]
            l2 = ((c[k, 0] - x) * (a[k, 1] - y) - (a[k, 0] - x) * (c[k, 1] - y)) / det[k]
            l3 = 1 - l1 - l2
            inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (l3 >= -1e-9)
            z = l1 * a[k, 2] + l2 * b[k, 2] + l3 * c[k, 2] - self.base
            h[jj[inside], ii[inside]] = np.maximum(h[jj[inside], ii[inside]], z[inside])
        return h

    def felt_at(self, x, y):
        """The felt height (m) at base-frame (x, y), bilinear between pixel centres."""
        i = (np.asarray(x) - self.x0) / RES_M - 0.5
        j = (np.asarray(y) - self.y0) / RES_M - 0.5
        return map_coordinates(self.felt, [np.atleast_1d(j), np.atleast_1d(i)], order=1, mode="nearest")

    def centroid(self, h, mask, walls):
        """Area centroid of the height field h over mask, with vertical walls at its edge."""
        gy, gx = np.gradient(h, RES_M)
        a = RES_M * RES_M * np.sqrt(1 + gx**2 + gy**2) * mask
        total = a.sum()
        c = np.array([(self.xx * a).sum(), (self.yy * a).sum(), ((self.base + h) * a).sum()])
        for axis in (0, 1) if walls else ():
            edge = mask ^ np.roll(mask, 1, axis=axis)
            wall = np.maximum(h, np.roll(h, 1, axis=axis)) * edge
            w = RES_M * wall
            total += w.sum()
            c += [(self.xx * w).sum(), (self.yy * w).sum(), ((self.base + wall / 2) * w).sum()]
        return c / total


def main():
    run = pathlib.Path(sys.argv[1])
    trials = sorted(run.glob("trial-*")) or [run]  # one trial writes into the run directory
    trial = run / f"trial-{int(sys.argv[2]):03d}" if len(sys.argv) > 2 else trials[0]
    config = tomllib.loads((run / "config.resolved.toml").read_text())
    field = Field(trial, config)
    truth = field.gt.mean(0)

    rows = []
    for t in trials:
        with open(t / "palpations.csv") as f:
            for p in csv.DictReader(f):
                x, y = float(p["contact_x_m"]), float(p["contact_y_m"])
                rows.append((field.felt_at(x, y)[0] * 1e3, int(p["hit"])))
    rows = np.array(rows).reshape(-1, 2)
    print(f"1. hits against the felt height at the contact ({len(rows)} palpations, {len(trials)} trials)")
    for lo in np.arange(np.floor(field.floor * 1e3), 8.0, 1.0):
        m = (rows[:, 0] >= lo) & (rows[:, 0] < lo + 1)
        if m.any():
            print(f"   felt {lo:+5.1f}..{lo + 1:+5.1f} mm: {m.sum():4d} palpations, hit fraction {rows[m, 1].mean():.2f}")

    print(f"2. felt-surface oracle ({trial.name}): centroid error of the felt surface kept where it stands >= h0")
    for h0 in (-4.0, -3.0, -2.0, -1.0, 0.0, 0.5, 1.0, 1.5, 2.0):
        mask = field.felt >= h0 * 1e-3
        c = field.centroid(np.maximum(field.felt, 0.0), mask, walls=False)
        e = (c - truth) * 1e3
        w = (field.centroid(np.maximum(field.felt, 0.0) * mask, mask, walls=True) - truth) * 1e3
        print(f"   h0 {h0:+.1f} mm: error {np.linalg.norm(e):.2f} mm (x {e[0]:+.2f}, y {e[1]:+.2f}, z {e[2]:+.2f}); with walls {np.linalg.norm(w):.2f} mm")

    print("3. deconvolution oracle: bounded Richardson-Lucy, Gaussian 1.5 mm, heights capped at the felt maximum")
    shift = -field.floor
    obs = field.felt + shift
    u, cap = obs.copy(), field.felt.max() + shift
    for it in range(1, 51):
        est = gaussian_filter(u, RIGID_SIGMA_M / RES_M, mode="nearest")
        u = np.minimum(u * gaussian_filter(obs / np.maximum(est, 1e-9), RIGID_SIGMA_M / RES_M, mode="nearest"), cap)
        if it in (10, 20, 50):
            h = u - shift
            c = field.centroid(np.maximum(h, 0.0), h > 0, walls=True)
            e = (c - truth) * 1e3
            print(f"   {it:2d} iterations: error {np.linalg.norm(e):.2f} mm (x {e[0]:+.2f}, y {e[1]:+.2f}, z {e[2]:+.2f})")


if __name__ == "__main__":
    main()
