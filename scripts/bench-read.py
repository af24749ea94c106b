"""Read throughput of the Python readers users reach for, on the same files as
`scanforge bench read`: laspy (lazrs backend) for LAZ, pye57 for E57, Open3D's read_point_cloud
for PLY. Disk to decoded arrays; median of N runs; prints one JSON line per file and reader.
Usage: bench-read.py N FILE..."""
import json, os, sys, time


def laspy_read(path):
    import laspy
    las = laspy.read(path, laz_backend=laspy.LazBackend.Lazrs)
    return len(las.x) if len(las.xyz) else 0


def laspy_parallel_read(path):
    import laspy
    las = laspy.read(path, laz_backend=laspy.LazBackend.LazrsParallel)
    return len(las.x) if len(las.xyz) else 0


def pye57_read(path):
    import pye57
    e = pye57.E57(path)
    n = 0
    for i in range(e.scan_count):
        n += len(e.read_scan_raw(i)["cartesianX"])
    return n


def open3d_read(path):
    import open3d as o3d
    return len(o3d.io.read_point_cloud(path).points)


# LAZ is timed with both of laspy's lazrs backends: single-threaded and parallel over chunks.
READERS = {".laz": [("laspy+lazrs", laspy_read), ("laspy+lazrs-parallel", laspy_parallel_read)],
           ".las": [("laspy", laspy_read)], ".e57": [("pye57", pye57_read)], ".ply": [("open3d", open3d_read)]}

repeat = int(sys.argv[1])
for path in sys.argv[2:]:
    for name, read in READERS[os.path.splitext(path)[1].lower()]:
        times, points = [], 0
        for _ in range(repeat):
            t = time.perf_counter()
            points = read(path)
            times.append(time.perf_counter() - t)
        times.sort()
        median = times[len(times) // 2]
        print(json.dumps({"file": os.path.basename(path), "reader": name, "points": points,
                          "median_s": round(median, 6), "points_per_s": round(points / median)}))
