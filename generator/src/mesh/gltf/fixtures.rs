//! Test files: GLB containers and the little-endian bytes of their BIN chunks.

use std::path::{Path, PathBuf};

/// A GLB container of `json` and a BIN chunk of `bin`, each chunk padded to 4 bytes.
pub fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let chunk = |kind: &[u8; 4], data: &[u8], pad: u8| {
        let mut c = data.to_vec();
        c.resize(data.len().div_ceil(4) * 4, pad);
        [&(c.len() as u32).to_le_bytes()[..], kind, &c].concat()
    };
    let body = [chunk(b"JSON", json.as_bytes(), b' '), chunk(b"BIN\0", bin, 0)].concat();
    [&b"glTF"[..], &2u32.to_le_bytes(), &(12 + body.len() as u32).to_le_bytes(), &body].concat()
}

/// A GLB of one node holding one primitive (`primitive`: its JSON members) whose `accessors` (the
/// JSON array's items) all read bufferView 0, which spans all of `bin`.
pub fn primitive_glb(primitive: &str, accessors: &str, bin: &[u8]) -> Vec<u8> {
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{{primitive}}}]}}],"accessors":[{accessors}],
        "bufferViews":[{{"buffer":0,"byteLength":{n}}}],"buffers":[{{"byteLength":{n}}}]}}"#,
        n = bin.len()
    );
    glb(&json, bin)
}

/// The JSON of a float VEC3 POSITION accessor of `count` points at byte `offset` of bufferView 0.
pub fn positions_accessor(offset: usize, count: usize, max: [f32; 3]) -> String {
    format!(
        r#"{{"bufferView":0,"byteOffset":{offset},"componentType":5126,"count":{count},"type":"VEC3",
        "min":[0,0,0],"max":[{},{},{}]}}"#,
        max[0], max[1], max[2]
    )
}

/// Little-endian bytes of `values`.
pub fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Writes `bytes` to `dir/name`.
pub fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}
