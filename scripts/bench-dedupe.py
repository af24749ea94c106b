"""The peer of `scanforge bench dedupe`: Open3D's voxel_down_sample (per-voxel averaging, the
closest operation Open3D has to the Gaussian barycentres of Li et al. §4) on the merged cloud that
`scanforge bench dedupe --merged-out` wrote, at the same voxel edge; median of N runs.
Usage: bench-dedupe.py N MERGED.ply RADIUS_M"""
import json, sys, time
import open3d as o3d

repeat, path, radius = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
cloud = o3d.io.read_point_cloud(path)
times, kept = [], 0
for _ in range(repeat):
    t = time.perf_counter()
    kept = len(cloud.voxel_down_sample(radius).points)
    times.append(time.perf_counter() - t)
times.sort()
print(json.dumps({"file": path, "points": len(cloud.points), "radius_m": radius, "open3d_voxel_kept": kept,
                  "open3d_voxel_median_s": round(times[len(times) // 2], 6)}))
