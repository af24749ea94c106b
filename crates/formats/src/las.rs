//! LAS and LAZ 1.2–1.4 through the `las` crate (pure Rust, LAZ via `laz`): scale and offset
//! applied, intensity (0–1), 16-bit colour (to 8-bit) and GPS time kept.

use crate::{FormatError, Limits, Problem};
use scanforge_geom::PointCloud;
use std::io::Cursor;

pub fn read_las(bytes: &[u8], limits: &Limits) -> Result<PointCloud, FormatError> {
    let bad = |e: las::Error| FormatError::invalid(Problem::new(format!("unreadable LAS/LAZ: {e}")));
    check_layout(bytes)?;
    // The reader needs an owned, 'static source. Opening it already sets up the LAZ decoder, so a
    // panic there is contained like one in decoding (below).
    let gave_up = || FormatError::invalid(Problem::new("the LAZ stream is corrupt (the decoder gave up)"));
    let mut reader = std::panic::catch_unwind(|| las::Reader::new(Cursor::new(bytes.to_vec())))
        .map_err(|_| gave_up())?
        .map_err(bad)?;
    let declared = reader.header().number_of_points();
    if declared > limits.max_points_per_cloud {
        return Err(FormatError::TooLarge(Problem::new(format!(
            "header declares {declared} points; the limit is {}",
            limits.max_points_per_cloud
        ))));
    }
    // Decoding allocates points × record length up front: bound it by what the bytes can hold
    // (LAZ compresses real scans 4–10×; 64× is beyond any), before anything is allocated. A
    // mutated header otherwise asked for 26 GB (tests/mutations.rs).
    let format = reader.header().point_format();
    let record = format.len() as u64 + format.extra_bytes as u64;
    let decoded = declared.saturating_mul(record.max(1));
    let ratio = if format.is_compressed { 64 } else { 1 };
    if decoded > (bytes.len() as u64).saturating_mul(ratio) || decoded > limits.max_entry_bytes {
        return Err(FormatError::invalid(Problem::new(format!(
            "header declares {declared} points of {record} bytes ({decoded} bytes), more than this {}-byte file can hold (truncated or corrupt?)",
            bytes.len()
        ))));
    }
    // The `laz` decoder asserts on some corrupt streams (found by tests/mutations.rs): a panic
    // there is the file's fault, reported as such, not a crash of the upload or the job.
    let data = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.read_all()))
        .map_err(|_| gave_up())?
        .map_err(bad)?;
    if (data.len() as u64) < declared {
        return Err(FormatError::invalid(Problem::new(format!(
            "header declares {declared} points but only {} could be read (truncated file?)",
            data.len()
        ))));
    }
    let positions: Vec<[f64; 3]> = data.x().zip(data.y()).zip(data.z()).map(|((x, y), z)| [x, y, z]).collect();
    let intensity: Vec<f32> = data.intensity().map(|i| i as f32 / u16::MAX as f32).collect();
    let colors = data.rgb().map(|rgb| rgb.map(|(r, g, b)| [(r >> 8) as u8, (g >> 8) as u8, (b >> 8) as u8]).collect());
    let time = data.gps_time().map(|t| t.collect());
    Ok(PointCloud { positions, intensity: Some(intensity), colors, time, ..Default::default() })
}

/// The LAZ chunk table, checked before `laz` sizes anything by it. `laz` finds the table by the
/// offset at the start of the point data, or, when that offset is not past it, by the file's last
/// 8 bytes; it reserves one entry per declared chunk, and its parallel decoder a buffer of the
/// largest chunk's point count and a buffer of the chunks' compressed sizes (`scripts/fuzz` found a
/// chunk claiming 2^63 points, a capacity-overflow panic, and a 460-byte file whose chunks claimed
/// gigabytes, which it zeroed until memory ran out). So: the table must lie in the file, its entries
/// must fit in it, the chunks' bytes too, and no chunk may hold more points than the header declares.
fn check_chunk_table(bytes: &[u8], header_size: u64, vlrs: u64, point_offset: u64) -> Result<(), FormatError> {
    use laz::laszip::{ChunkTable, LazVlr};
    let len = bytes.len() as u64;
    let bad = |what: String| FormatError::invalid(Problem::new(format!("{what} (corrupt LAZ)")));
    // The laszip VLR (user "laszip encoded", record 22204) describes the chunking.
    let mut vlr_at = header_size;
    let mut laszip = None;
    for _ in 0..vlrs {
        let (Some(user), Some(record), Some(length)) =
            (slice(bytes, vlr_at + 2, 16), le(bytes, vlr_at + 18, 2), le(bytes, vlr_at + 20, 2))
        else {
            break;
        };
        if user.starts_with(LazVlr::USER_ID.as_bytes()) && record == u64::from(LazVlr::RECORD_ID) {
            laszip = slice(bytes, vlr_at + 54, length as usize);
        }
        vlr_at += 54 + length;
    }
    let vlr = laszip
        .and_then(|data| LazVlr::from_buffer(data).ok())
        .ok_or_else(|| bad("the compressed file has no readable laszip VLR".into()))?;
    // The compressed items make up one point record exactly (`laz` divides and asserts by it).
    let record = le(bytes, 105, 2).unwrap_or(0);
    if vlr.items_size() == 0 || vlr.items_size() != record {
        return Err(bad(format!(
            "the laszip VLR describes {}-byte points; the header's records are {record} bytes",
            vlr.items_size()
        )));
    }
    let offset_at = |o: u64| le(bytes, o, 8).map(|v| v as i64);
    let mut table = offset_at(point_offset).unwrap_or(-1);
    if table <= point_offset as i64 {
        table = if len >= 8 { offset_at(len - 8).unwrap_or(-1) } else { -1 };
    }
    if table <= 0 || (table as u64).saturating_add(8) > len {
        // No usable table: `laz` reads fixed-size chunks without one and refuses variable ones.
        return Ok(());
    }
    let chunks = le(bytes, table as u64 + 4, 4).unwrap_or(0);
    if chunks.saturating_mul(8) > len {
        return Err(bad(format!("the chunk table declares {chunks} chunks, more than this {len}-byte file holds")));
    }
    let declared = declared_points(bytes);
    let mut source = Cursor::new(bytes);
    source.set_position(point_offset);
    let entries = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ChunkTable::read_from(source, &vlr)))
        .map_err(|_| bad("the chunk table does not decode".into()))?;
    let Ok(entries) = entries else {
        return Ok(()); // `laz` reports an unreadable table itself, before allocating by it.
    };
    // The parallel decoder reads a run of chunks into one buffer sized by their `byte_count`s.
    let compressed = entries.as_ref().iter().fold(0u64, |sum, e| sum.saturating_add(e.byte_count));
    if compressed > len {
        return Err(bad(format!("the chunk table's chunks hold {compressed} bytes, more than this {len}-byte file")));
    }
    let largest = entries.as_ref().iter().map(|e| e.point_count).max().unwrap_or(0);
    if vlr.uses_variable_size_chunks() && largest > declared {
        return Err(bad(format!("a chunk declares {largest} points; the header declares {declared} in all")));
    }
    if largest > 1 << 32 {
        return Err(bad(format!("a chunk of {largest} points")));
    }
    Ok(())
}

/// `n` bytes at `at`, when the file has them.
fn slice(bytes: &[u8], at: u64, n: usize) -> Option<&[u8]> {
    let start = usize::try_from(at).ok()?;
    bytes.get(start..start.checked_add(n)?)
}

/// The little-endian unsigned integer of `n` ≤ 8 bytes at `at`, when the file has them.
fn le(bytes: &[u8], at: u64, n: usize) -> Option<u64> {
    let mut buffer = [0u8; 8];
    buffer[..n].copy_from_slice(slice(bytes, at, n)?);
    Some(u64::from_le_bytes(buffer))
}

/// The point count the header declares (the 64-bit one of LAS 1.4 when it is larger).
fn declared_points(bytes: &[u8]) -> u64 {
    let legacy = le(bytes, 107, 4).unwrap_or(0);
    let wide = match bytes.get(25) {
        Some(minor) if *minor >= 4 => le(bytes, 247, 8).unwrap_or(0),
        _ => 0,
    };
    legacy.max(wide)
}

/// Walks the lengths the file declares (header, VLRs, EVLRs, the LAZ chunk table) and refuses
/// any that reach past its bytes, before `las` allocates by them: mutated headers made it ask
/// for 26 GB (tests/mutations.rs). Offsets from the LAS 1.4 specification, table 3.
fn check_layout(bytes: &[u8]) -> Result<(), FormatError> {
    let len = bytes.len() as u64;
    let bad = |what: String| FormatError::invalid(Problem::new(format!("{what} (truncated or corrupt LAS/LAZ)")));
    let u16_at = |at: u64| le(bytes, at, 2);
    let u32_at = |at: u64| le(bytes, at, 4);
    let u64_at = |at: u64| le(bytes, at, 8);
    let (Some(header_size), Some(point_offset), Some(vlrs)) = (u16_at(94), u32_at(96), u32_at(100)) else {
        return Err(bad("the header is shorter than 227 bytes".into()));
    };
    if header_size > len || point_offset > len {
        return Err(bad(format!(
            "header size {header_size} or point offset {point_offset} is past the end of the {len}-byte file"
        )));
    }
    let mut at = header_size;
    for i in 0..vlrs {
        let length = u16_at(at + 20).ok_or_else(|| bad(format!("VLR {i} starts past the end")))?;
        at += 54 + length;
        if at > len {
            return Err(bad(format!("VLR {i} ends past the end of the file")));
        }
    }
    let minor = bytes.get(25).copied().unwrap_or(0);
    if minor >= 4 {
        let (Some(mut evlr_at), Some(evlrs)) = (u64_at(235), u32_at(243)) else {
            return Err(bad("the LAS 1.4 header is short".into()));
        };
        for i in 0..evlrs {
            let length = u64_at(evlr_at + 20).ok_or_else(|| bad(format!("EVLR {i} starts past the end")))?;
            evlr_at = evlr_at.saturating_add(60).saturating_add(length);
            if evlr_at > len {
                return Err(bad(format!("EVLR {i} declares {length} bytes, past the end of the file")));
            }
        }
    }
    let compressed = bytes.get(104).is_some_and(|f| f & 0x80 != 0);
    if compressed {
        check_chunk_table(bytes, header_size, vlrs, point_offset)?;
    }
    Ok(())
}
