"""A big target built fast, and this process's memory figures: shared by
tests/addon/test_addon_bigmesh.py and tools/bench_addon.py (which loads this file by path).

numpy arrays -> foreach_set, no Python loop over faces.
"""

from __future__ import annotations

import numpy as np


# --------------------------------------------------------------------------------------
# A big target, fast: numpy arrays -> foreach_set (no Python loop over faces)


def big_box_arrays(per_side: int, size=(0.5, 0.5, 0.45)) -> tuple[np.ndarray, np.ndarray]:
    """A closed box (six grids of per_side x per_side quads, outward normals, its base
    centred on the origin): vertices (V, 3) float32, quads (6 per_side^2, 4) int32."""
    n = int(per_side)
    u = np.linspace(0.0, 1.0, n + 1)
    gu, gv = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    sides = (((0, 0, 0), (0, 1, 0), (1, 0, 0)),   # bottom, -z
             ((0, 0, 1), (1, 0, 0), (0, 1, 0)),   # top, +z
             ((0, 0, 0), (1, 0, 0), (0, 0, 1)),   # -y
             ((0, 1, 0), (0, 0, 1), (1, 0, 0)),   # +y
             ((0, 0, 0), (0, 0, 1), (0, 1, 0)),   # -x
             ((1, 0, 0), (0, 1, 0), (0, 0, 1)))   # +x
    verts = np.concatenate([np.asarray(o, float) + gu[:, None] * np.asarray(a, float) + gv[:, None] * np.asarray(b, float)
                            for o, a, b in sides])
    verts = verts * np.asarray(size) - np.array([size[0] / 2, size[1] / 2, 0.0])
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    base = (i * (n + 1) + j).ravel()
    quad = np.stack([base, base + n + 1, base + n + 2, base + 1], axis=1)
    quads = np.concatenate([quad + k * (n + 1) ** 2 for k in range(6)])
    return verts.astype(np.float32), quads.astype(np.int32)


def add_big_box(bpy, name: str = "Big Box", per_side: int = 578, location=(0.0, 1.6, 0.0), rotation_z: float = 0.0):
    """Link a big box mesh object into the scene (per_side 578: 2,004,504 quads)."""
    verts, quads = big_box_arrays(per_side)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.ravel())
    mesh.loops.add(quads.size)
    mesh.loops.foreach_set("vertex_index", quads.ravel())
    mesh.polygons.add(len(quads))
    mesh.polygons.foreach_set("loop_start", np.arange(0, quads.size, 4, dtype=np.int32))
    mesh.update(calc_edges=True)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = (0.0, 0.0, rotation_z)
    return obj


# --------------------------------------------------------------------------------------
# Memory


def reset_peak_rss() -> bool:
    """Reset this process's RSS high-water mark (Linux: /proc/self/clear_refs, 5)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")
