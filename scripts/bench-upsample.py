"""The peers of `scanforge bench upsample`: the classical image-space interpolations of
`shared/bench/upsample_baselines.py` (scipy's nearest-pixel fill and Delaunay-linear `griddata`,
the closest peer to Wang et al.'s ray-triangle method) on the same input rings, scored the same
way: each interpolated point's distance to its nearest held-out real point (Table 1 columns).

The archive comes from `scanforge kitti FRAME --keep-every K`; DENSE.ply is our dense cloud from
`scanforge run` on it. Peers are scored twice: on every pixel of their footprint (as the shared
script does) and on exactly the pixels our dense cloud filled, so the accuracy is compared on the
same pixels.
Usage: bench-upsample.py N ARCHIVE.zip DENSE.ply"""
import io, json, os, sys, time, zipfile
import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "../../shared/bench"))
import upsample_baselines as peers  # noqa: E402

TYPES = {"double": "<f8", "float": "<f4", "uchar": "u1", "ushort": "<u2", "int": "<i4", "uint": "<u4"}


def read_ply(data):
    """Our binary little-endian PLY vertices as a structured array."""
    head, _, body = data.partition(b"end_header\n")
    fields, n = [], 0
    for line in head.decode().splitlines():
        p = line.split()
        if p[:2] == ["element", "vertex"]:
            n = int(p[2])
        elif p and p[0] == "property":
            fields.append((p[2], TYPES[p[1]]))
    return np.frombuffer(body, dtype=np.dtype(fields), count=n)


def xyz(v):
    return np.c_[v["x"], v["y"], v["z"]]


def stats(d):
    return {"points": int(len(d)), "mean_m": round(float(d.mean()), 4), "sigma_m": round(float(d.std()), 4),
            "beyond": [round(float((d > t).mean()), 4) for t in (0.2, 0.4, 0.6, 0.8)]}


def main(repeat, archive, dense_path):
    z = zipfile.ZipFile(archive)
    manifest = json.loads(z.read("manifest.json"))
    station = manifest["stations"][0]
    image = station["images"][0]
    cam = image["camera"]
    fx, fy, cx, cy, w, h = (cam[k] for k in ("fx", "fy", "cx", "cy", "width", "height"))
    camera_to_sensor = np.array(image["pose"]["matrix"])
    sensor_to_camera = np.linalg.inv(camera_to_sensor)
    kept = xyz(read_ply(z.read(station["cloud"])))
    held = xyz(read_ply(z.read(manifest["ground_truth"]["points"])))
    to_cam = lambda p: (sensor_to_camera[:3, :3] @ p.T).T + sensor_to_camera[:3, 3]  # noqa: E731
    to_sensor = lambda p: (camera_to_sensor[:3, :3] @ p.T).T + camera_to_sensor[:3, 3]  # noqa: E731
    c = to_cam(kept)
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = np.floor(fx * c[:, 0] / c[:, 2] + cx), np.floor(fy * c[:, 1] / c[:, 2] + cy)
    ok = (c[:, 2] > 0.5) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    u, v, depth = u[ok].astype(int), v[ok].astype(int), c[ok, 2]
    sparse = peers.depth_image(u, v, depth, h, w)
    rgb = np.zeros((h, w, 3), np.uint8)  # neither nearest nor linear looks at colour
    # Our pixels: the dense cloud reprojected.
    ours = to_cam(xyz(read_ply(open(dense_path, "rb").read())))
    ou = np.floor(fx * ours[:, 0] / ours[:, 2] + cx).astype(int).clip(0, w - 1)
    ov = np.floor(fy * ours[:, 1] / ours[:, 2] + cy).astype(int).clip(0, h - 1)
    our_mask = np.zeros((h, w), bool)
    our_mask[ov, ou] = True
    rows = np.zeros(h, bool)
    rows[v.min():v.max() + 1] = True
    cols = np.zeros(w, bool)
    cols[u.min():u.max() + 1] = True
    footprint = rows[:, None] & cols[None, :]
    tree = cKDTree(held)
    out = {"archive": os.path.basename(archive), "input_in_view": int(ok.sum()), "held_out": int(len(held)),
           "ours_on_its_pixels": stats(tree.query(to_sensor(ours))[0]), "peers": {}}
    for name in ("nearest", "linear"):
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            dense = peers.METHODS[name](sparse, rgb)
            times.append(time.perf_counter() - t)
        times.sort()
        row = {"median_s": round(times[len(times) // 2], 4)}
        for label, mask in (("footprint", footprint), ("our_pixels", our_mask)):
            m = mask & (dense > 0.5)
            vv, uu = np.nonzero(m)
            zz = dense[m]
            pts = np.c_[((uu + 0.5) - cx) * zz / fx, ((vv + 0.5) - cy) * zz / fy, zz]
            row[label] = stats(tree.query(to_sensor(pts))[0])
        out["peers"][name] = row
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2], sys.argv[3])
