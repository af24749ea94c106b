//! glTF 2.0 binary (GLB) for meshes: positions (f32, with the min/max the spec requires), vertex
//! normals, `COLOR_0` as normalised u8 RGBA, u32 indices; no Draco (viewers would need a CDN for
//! it). Written by hand: a GLB is a 12-byte header, one JSON chunk and one binary chunk, and
//! `gltf-json` would add a dependency for the few lines of JSON below.

use scanforge_geom::Mesh;

/// The GLB of `mesh`, its positions shifted by `-origin` (f32 cannot hold large world
/// coordinates; the caller places the node at `origin`). `fallback` colours an uncoloured mesh.
pub fn mesh_to_glb(mesh: &Mesh, origin: [f64; 3], fallback: [u8; 3]) -> Vec<u8> {
    let positions: Vec<[f32; 3]> = mesh
        .vertices
        .iter()
        .map(|v| [(v[0] - origin[0]) as f32, (v[1] - origin[1]) as f32, (v[2] - origin[2]) as f32])
        .collect();
    let normals = vertex_normals(&positions, &mesh.faces);
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in &positions {
        for a in 0..3 {
            min[a] = min[a].min(p[a]);
            max[a] = max[a].max(p[a]);
        }
    }
    if positions.is_empty() {
        (min, max) = ([0.0; 3], [0.0; 3]);
    }
    let mut bin = Vec::with_capacity(mesh.faces.len() * 12 + positions.len() * 28);
    for f in &mesh.faces {
        for i in f {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let index_len = bin.len();
    for p in &positions {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let position_len = bin.len() - index_len;
    for n in &normals {
        for c in n {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let normal_len = bin.len() - index_len - position_len;
    for i in 0..positions.len() {
        let c = mesh.colors.as_ref().and_then(|c| c.get(i)).copied().unwrap_or(fallback);
        bin.extend_from_slice(&[c[0], c[1], c[2], 255]);
    }
    let color_len = bin.len() - index_len - position_len - normal_len;
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let (v, f) = (positions.len(), mesh.faces.len() * 3);
    let json = serde_json::json!({
        "asset": {"version": "2.0", "generator": "scanforge"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1, "NORMAL": 2, "COLOR_0": 3}, "indices": 0, "mode": 4}]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": index_len, "target": 34963},
            {"buffer": 0, "byteOffset": index_len, "byteLength": position_len, "target": 34962},
            {"buffer": 0, "byteOffset": index_len + position_len, "byteLength": normal_len, "target": 34962},
            {"buffer": 0, "byteOffset": index_len + position_len + normal_len, "byteLength": color_len, "target": 34962},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5125, "count": f, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5126, "count": v, "type": "VEC3", "min": min, "max": max},
            {"bufferView": 2, "componentType": 5126, "count": v, "type": "VEC3"},
            {"bufferView": 3, "componentType": 5121, "normalized": true, "count": v, "type": "VEC4"},
        ],
    });
    let mut json = json.to_string().into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Area-weighted vertex normals (unit length; +z for isolated vertices).
fn vertex_normals(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut normals = vec![[0.0f32; 3]; positions.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| positions[i as usize]);
        let (u, w) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
        let n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
        for &i in f {
            for k in 0..3 {
                normals[i as usize][k] += n[k];
            }
        }
    }
    for n in &mut normals {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        *n = if len > 0.0 { [n[0] / len, n[1] / len, n[2] / len] } else { [0.0, 0.0, 1.0] };
    }
    normals
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_glb_reads_back_with_gltf() {
        let mesh = Mesh {
            vertices: vec![[1000.0, 0.0, 0.0], [1001.0, 0.0, 0.0], [1000.0, 1.0, 0.0], [1000.0, 0.0, 1.0]],
            faces: vec![[0, 1, 2], [0, 3, 1]],
            colors: Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]]),
        };
        let bytes = mesh_to_glb(&mesh, [1000.0, 0.0, 0.0], [1, 2, 3]);
        assert_eq!(bytes.len() % 4, 0);
        let glb = gltf::Gltf::from_slice(&bytes).expect("valid GLB");
        let blob = glb.blob.clone().expect("binary chunk");
        let prim = glb.meshes().next().expect("mesh").primitives().next().expect("primitive");
        let reader = prim.reader(|_| Some(&blob));
        let positions: Vec<[f32; 3]> = reader.read_positions().expect("positions").collect();
        assert_eq!(positions[1], [1.0, 0.0, 0.0], "shifted by the origin");
        let colors: Vec<[u8; 4]> = reader.read_colors(0).expect("colours").into_rgba_u8().collect();
        assert_eq!(colors[2], [0, 0, 255, 255]);
        let indices: Vec<u32> = reader.read_indices().expect("indices").into_u32().collect();
        assert_eq!(indices, [0, 1, 2, 0, 3, 1]);
        let normals: Vec<[f32; 3]> = reader.read_normals().expect("normals").collect();
        assert!((normals[2][2] - 1.0).abs() < 1e-6, "{:?}", normals[2]);
    }
}
