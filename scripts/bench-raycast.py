"""The peer of `scanforge bench raycast`: Open3D's RaycastingScene (Embree) on the same mesh
and the same rays (written by `scanforge bench raycast --mesh-out M --rays-out R`), all cores,
median of N runs. Usage: bench-raycast.py MESH.ply RAYS.f32 N"""
import json, sys, time

import numpy as np
import open3d as o3d

mesh = o3d.io.read_triangle_mesh(sys.argv[1])
rays = np.fromfile(sys.argv[2], dtype="<f4").reshape(-1, 6)
scene = o3d.t.geometry.RaycastingScene()
scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
tensor = o3d.core.Tensor(rays, dtype=o3d.core.Dtype.Float32)
times, hits = [], 0
for _ in range(int(sys.argv[3])):
    t = time.perf_counter()
    result = scene.cast_rays(tensor)
    hits = int(np.isfinite(result["t_hit"].numpy()).sum())
    times.append(time.perf_counter() - t)
times.sort()
median = times[len(times) // 2]
print(json.dumps({"peer": "open3d RaycastingScene", "triangles": len(mesh.triangles), "rays": len(rays), "hits": hits, "median_s": round(median, 4), "rays_per_s": round(len(rays) / median)}))
