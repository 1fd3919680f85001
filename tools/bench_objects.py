"""Time and peak memory of point clouds and distance queries on a ~2-million-face mesh.

    python tools/bench_objects.py [--faces 2000000] [--points 10000] [--kind chair]

The mesh is a library object with every face cut into n x n smaller ones (n picked to
reach ``--faces``), so it keeps the object's shape and stays watertight. Per step: wall
time, CPU time of this process (the honest figure on a shared machine) and peak memory
that numpy allocates (tracemalloc) above what was already allocated.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

from core.geometry.mesh_distance import MeshQuery
from core.objects.canonical import canonicalize_mesh
from core.objects.library import make_object
from core.objects.point_cloud import sample_surface_points


def refine(vertices: np.ndarray, faces: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cut every triangle into n^2: (V, 3), (F, 3) -> (F * (n+1)(n+2)/2, 3), (F n^2, 3).

    Points are w_a a + w_b b + w_c c with weights i/n computed from integers, summed
    first + second + third: on an edge shared by two faces one weight is exactly 0 and
    IEEE addition commutes, so both faces produce bit-identical edge points and welding
    (in validation) closes the mesh again.
    """
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = ii + jj <= n
    i, j = ii[keep], jj[keep]
    wb, wc = i / n, j / n
    wa = (n - i - j) / n
    local = -np.ones((n + 1, n + 1), dtype=np.int64)
    local[i, j] = np.arange(i.size)
    # Up triangles (i, j), (i+1, j), (i, j+1); down triangles (i+1, j), (i+1, j+1), (i, j+1).
    ui, uj = np.nonzero((ii + jj) <= n - 1)
    up = np.stack([local[ui, uj], local[ui + 1, uj], local[ui, uj + 1]], axis=1)
    di, dj = np.nonzero((ii + jj) <= n - 2)
    down = np.stack([local[di + 1, dj], local[di + 1, dj + 1], local[di, dj + 1]], axis=1)
    pattern = np.concatenate([up, down])
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    points = (wa[None, :, None] * a[:, None] + wb[None, :, None] * b[:, None]) + wc[None, :, None] * c[:, None]
    out_faces = (pattern[None] + (np.arange(len(faces)) * i.size)[:, None, None]).reshape(-1, 3)
    return points.reshape(-1, 3), out_faces


class _Step:
    """Context manager: wall time and tracemalloc peak of one step."""

    def __init__(self, label: str, rows: list):
        self.label, self.rows = label, rows

    def __enter__(self):
        tracemalloc.reset_peak()
        self.base = tracemalloc.get_traced_memory()[0]
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        dt, cpu = time.perf_counter() - self.t0, time.process_time() - self.c0
        peak = tracemalloc.get_traced_memory()[1] - self.base
        self.rows.append((self.label, dt, cpu, peak / 2**20))
        print(f"{self.label:62s} {dt:7.2f} s {cpu:7.2f} s {peak / 2**20:8.1f} MiB", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--faces", type=int, default=2_000_000)
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--kind", default="chair")
    args = parser.parse_args(argv)

    obj = make_object(args.kind, 0)
    n = int(np.ceil(np.sqrt(args.faces / len(obj.faces))))
    vertices, faces = refine(obj.vertices, obj.faces, n)
    print(f"{args.kind}: {len(obj.faces)} faces x {n}^2 = {len(faces):,} faces, {len(vertices):,} vertices before welding")
    rows: list = []
    print(f"{'step':62s} {'wall':>9s} {'CPU':>9s} {'peak':>12s}")
    tracemalloc.start()
    with _Step("canonicalize_mesh (validate, weld, frame)", rows):
        canon = canonicalize_mesh(vertices, faces)
    print(f"  welded to {len(canon.vertices):,} vertices, watertight={canon.report.is_watertight}")
    with _Step("point cloud, 5000 points (CanonicalObject.point_cloud)", rows):
        canon.point_cloud(5000, seed=0)
    with _Step("sample_surface_points, 5000 points, raw arrays", rows):
        sample_surface_points(canon.vertices, canon.faces, 5000, seed=0)
    with _Step("MeshQuery(...) (validate, orient pieces)", rows):
        query = MeshQuery(canon.vertices, canon.faces)
    print(f"  method={query.method}")
    with _Step("  build face tree", rows):
        query._distance_tree
    with _Step("  build k-d tree of leaf representatives", rows):
        query._leaf_kdtree
    rng = np.random.default_rng(1)
    surface = canon.point_cloud(args.points, seed=2).astype(np.float64)
    near = surface + rng.normal(scale=0.02, size=surface.shape)
    lo, hi = canon.vertices.min(axis=0) - 0.3, canon.vertices.max(axis=0) + 0.3
    box = rng.uniform(lo, hi, size=(args.points, 3))
    for label, pts in ((f"{args.points} points within ~2 cm of the surface", near),
                       (f"{args.points} points uniform in the box + 0.3 m", box)):
        with _Step(f"unsigned_distance, {label}", rows):
            query.unsigned_distance(pts)
        with _Step(f"contains, {label}", rows):
            inside = query.contains(pts)
        with _Step(f"signed_distance, {label}", rows):
            query.signed_distance(pts)
        print(f"  {inside.mean() * 100:.1f}% inside")
    tracemalloc.stop()


if __name__ == "__main__":
    main()
