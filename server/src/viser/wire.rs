//! The viser 1.1.1 wire format (`shared/design/viser-protocol.md` §3). One server→client binary
//! frame: `[u64 LE msgpack length][u64 LE zstd length][zstd(msgpack envelope)]`, zero padding to
//! 8, then the raw array buffers, each 8-byte aligned. Arrays appear in the msgpack as
//! `{"__binary_index": i, "dtype": "<f4"}` placeholders.

use rmpv::Value;

/// The client version this server speaks; the handshake must match it exactly.
pub const VISER_VERSION: &str = "1.1.1";

/// One message and the array buffers its placeholders index (indices local to the message).
#[derive(Debug, Clone, PartialEq)]
pub struct Msg {
    pub value: Value,
    pub buffers: Vec<Vec<u8>>,
}

/// A map with string keys, `type` last (as viser writes it).
pub fn message(kind: &str, fields: Vec<(&str, Value)>, buffers: Vec<Vec<u8>>) -> Msg {
    let mut entries: Vec<(Value, Value)> = fields.into_iter().map(|(k, v)| (Value::from(k), v)).collect();
    entries.push((Value::from("type"), Value::from(kind)));
    Msg { value: Value::Map(entries), buffers }
}

/// A map with string keys.
pub fn map(fields: Vec<(&str, Value)>) -> Value {
    Value::Map(fields.into_iter().map(|(k, v)| (Value::from(k), v)).collect())
}

/// The placeholder of buffer `index` with numpy dtype string `dtype` (`<f4`, `|u1`, `<u4`).
pub fn placeholder(index: usize, dtype: &str) -> Value {
    map(vec![("__binary_index", Value::from(index as u64)), ("dtype", Value::from(dtype))])
}

/// Little-endian bytes of f32 triples.
pub fn f32_bytes(values: &[[f32; 3]]) -> Vec<u8> {
    values.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

/// Encodes messages as one frame.
pub fn encode_frame(messages: &[&Msg], timestamp_sec: f64) -> Vec<u8> {
    let mut buffers: Vec<&[u8]> = Vec::new();
    let mut values = Vec::with_capacity(messages.len());
    for m in messages {
        let offset = buffers.len();
        values.push(renumber(&m.value, offset));
        buffers.extend(m.buffers.iter().map(Vec::as_slice));
    }
    let envelope = map(vec![
        ("messages", Value::Array(values)),
        ("timestampSec", Value::F64(timestamp_sec)),
        ("binaryBufferLengths", Value::Array(buffers.iter().map(|b| Value::from(b.len() as u64)).collect())),
    ]);
    let mut packed = Vec::new();
    // Writing into a Vec cannot fail.
    let _ = rmpv::encode::write_value(&mut packed, &envelope);
    let compressed = zstd_raw_frame(&packed);
    let mut out = Vec::with_capacity(16 + compressed.len() + buffers.iter().map(|b| b.len() + 8).sum::<usize>());
    out.extend_from_slice(&(packed.len() as u64).to_le_bytes());
    out.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
    out.extend_from_slice(&compressed);
    for b in buffers {
        out.resize(out.len().next_multiple_of(8), 0);
        out.extend_from_slice(b);
    }
    out
}

/// A copy of `value` with every `__binary_index` moved by `offset`.
fn renumber(value: &Value, offset: usize) -> Value {
    match value {
        Value::Map(entries) => Value::Map(
            entries
                .iter()
                .map(|(k, v)| match (k.as_str(), v.as_u64()) {
                    (Some("__binary_index"), Some(i)) => (k.clone(), Value::from(i + offset as u64)),
                    _ => (k.clone(), renumber(v, offset)),
                })
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.iter().map(|v| renumber(v, offset)).collect()),
        other => other.clone(),
    }
}

/// A zstd frame of Raw (stored) blocks. The client always runs the zstd decoder, but only the
/// small msgpack part goes through it (arrays travel raw), so compressing it buys little;
/// raw blocks keep a C library (zstd-sys) out of the build. Layout (RFC 8878 §3.1): magic,
/// frame header descriptor 0xA0 (single segment, 4-byte content size), the size, then blocks
/// of at most 128 KiB with a 3-byte header `size << 3 | type << 1 | last` (type 0 = Raw).
pub fn zstd_raw_frame(data: &[u8]) -> Vec<u8> {
    const MAX_BLOCK: usize = 128 * 1024;
    let mut out = Vec::with_capacity(data.len() + 9 + 3 * (data.len() / MAX_BLOCK + 1));
    out.extend_from_slice(&[0x28, 0xB5, 0x2F, 0xFD, 0xA0]);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    let mut chunks = data.chunks(MAX_BLOCK).peekable();
    if chunks.peek().is_none() {
        out.extend_from_slice(&[1, 0, 0]);
    }
    while let Some(chunk) = chunks.next() {
        let last = chunks.peek().is_none() as u32;
        let header = ((chunk.len() as u32) << 3) | last;
        out.extend_from_slice(&header.to_le_bytes()[..3]);
        out.extend_from_slice(chunk);
    }
    out
}

/// Decodes a frame into its messages with placeholders resolved to `(dtype, bytes)` (tests and
/// diagnostics). `decompress` undoes the zstd part.
pub fn decode_frame(frame: &[u8], decompress: impl Fn(&[u8]) -> Vec<u8>) -> Option<(Value, Vec<Vec<u8>>)> {
    let len = |at: usize| frame.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize);
    let (_, compressed_len) = (len(0)?, len(8)?);
    let packed = decompress(frame.get(16..16 + compressed_len)?);
    let envelope = rmpv::decode::read_value(&mut packed.as_slice()).ok()?;
    let lengths: Vec<usize> = envelope_get(&envelope, "binaryBufferLengths")?
        .as_array()?
        .iter()
        .filter_map(|v| v.as_u64())
        .map(|v| v as usize)
        .collect();
    let mut offset = 16 + compressed_len;
    let mut buffers = Vec::new();
    for l in lengths {
        offset = offset.next_multiple_of(8);
        buffers.push(frame.get(offset..offset + l)?.to_vec());
        offset += l;
    }
    Some((envelope, buffers))
}

/// A key of a msgpack map.
pub fn envelope_get<'a>(value: &'a Value, key: &str) -> Option<&'a Value> {
    value.as_map()?.iter().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unzstd(data: &[u8]) -> Vec<u8> {
        use std::io::Read;
        let mut out = Vec::new();
        ruzstd::decoding::StreamingDecoder::new(data).expect("zstd frame").read_to_end(&mut out).expect("decode");
        out
    }

    #[test]
    fn raw_zstd_frames_decode_with_a_real_decoder() {
        for size in [0, 1, 1000, 128 * 1024, 300_000] {
            let data: Vec<u8> = (0..size).map(|i| (i * 7 % 251) as u8).collect();
            assert_eq!(unzstd(&zstd_raw_frame(&data)), data, "size {size}");
        }
    }

    #[test]
    fn frames_round_trip_with_aligned_buffers_and_renumbered_placeholders() {
        let a = message(
            "PointCloudMessage",
            vec![("points", placeholder(0, "<f4")), ("colors", placeholder(1, "|u1"))],
            vec![f32_bytes(&[[1.0, 2.0, 3.0]]), vec![9, 9, 9]],
        );
        let b = message("MeshMessage", vec![("vertices", placeholder(0, "<f4"))], vec![f32_bytes(&[[4.0, 5.0, 6.0]])]);
        let frame = encode_frame(&[&a, &b], 1.5);
        let (envelope, buffers) = decode_frame(&frame, unzstd).expect("decodes");
        assert_eq!(buffers.len(), 3);
        assert_eq!(buffers[1], vec![9, 9, 9]);
        let messages = envelope_get(&envelope, "messages").and_then(Value::as_array).expect("messages");
        let index = envelope_get(&messages[1], "vertices")
            .and_then(|p| envelope_get(p, "__binary_index"))
            .and_then(Value::as_u64);
        assert_eq!(index, Some(2), "the second message's buffer follows the first's two");
        assert_eq!(envelope_get(&messages[0], "type").and_then(Value::as_str), Some("PointCloudMessage"));
        assert_eq!(f32::from_le_bytes(buffers[2][0..4].try_into().expect("4 bytes")), 4.0);
    }

    #[test]
    fn decodes_a_real_viser_frame() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/viser/frame002_real_viser.bin");
        let frame = std::fs::read(path).expect("the real frame in shared/viser");
        let (envelope, buffers) = decode_frame(&frame, unzstd).expect("decodes");
        let messages = envelope_get(&envelope, "messages").and_then(Value::as_array).expect("messages");
        let kinds: Vec<&str> =
            messages.iter().filter_map(|m| envelope_get(m, "type").and_then(Value::as_str)).collect();
        assert_eq!(kinds, ["RemoveSceneNodeMessage", "GuiUpdateMessage", "SceneNodeUpdateMessage"]);
        assert_eq!(buffers.len(), 1);
    }
}
