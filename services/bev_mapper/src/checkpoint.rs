//! Saving the map to a file and restoring it after a restart.
//!
//! # Format (little-endian)
//! `b"SKBEVMAP"`, u32 version = 1, u32 size, u32 tile, f64 resolution, i64 tile_x0, i64 tile_y0,
//! u8 placed, then occupancy and explored (`size²` bytes each), u32 archived tile count and per
//! tile i64 x, i64 y and `2·tile²` bytes. Written to a temporary file and renamed, so a crash
//! mid-write leaves the previous checkpoint intact.

use std::collections::HashMap;
use std::io::{Read, Write};
use std::path::Path;

use crate::map::GlobalMap;

const MAGIC: &[u8; 8] = b"SKBEVMAP";
const VERSION: u32 = 1;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    #[error("checkpoint {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// The file is not a map checkpoint of this version.
    #[error("checkpoint {path}: not a version-{VERSION} map checkpoint")]
    Format { path: String },
    /// The checkpoint's grid geometry differs from the configured map.
    #[error("checkpoint {path}: map geometry differs from the configured one")]
    Geometry { path: String },
}

/// Writes `map` to `path` atomically.
pub fn save(map: &GlobalMap, path: &Path) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    };
    let p = map.params();
    let (tx, ty, placed) = map.placement();
    let mut buf = Vec::with_capacity(2 * map.occupancy().len() + 64);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&VERSION.to_le_bytes());
    buf.extend_from_slice(&(p.size_cells as u32).to_le_bytes());
    buf.extend_from_slice(&(p.tile_cells as u32).to_le_bytes());
    buf.extend_from_slice(&p.resolution_m.to_le_bytes());
    buf.extend_from_slice(&tx.to_le_bytes());
    buf.extend_from_slice(&ty.to_le_bytes());
    buf.push(placed as u8);
    buf.extend_from_slice(map.occupancy());
    buf.extend_from_slice(map.explored());
    buf.extend_from_slice(&(map.archive().len() as u32).to_le_bytes());
    for ((x, y), t) in map.archive() {
        buf.extend_from_slice(&x.to_le_bytes());
        buf.extend_from_slice(&y.to_le_bytes());
        buf.extend_from_slice(t);
    }
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(&buf).map_err(io)?;
    f.sync_all().map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Replaces `map`'s contents with the checkpoint at `path`; on any error `map` is unchanged.
pub fn restore(map: &mut GlobalMap, path: &Path) -> Result<(), CheckpointError> {
    let name = path.display().to_string();
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| CheckpointError::Io {
            path: name.clone(),
            source,
        })?;
    let format = || CheckpointError::Format { path: name.clone() };
    let mut r = Reader { b: &bytes, at: 0 };
    if r.take(8).ok_or_else(format)? != MAGIC || r.u32().ok_or_else(format)? != VERSION {
        return Err(format());
    }
    let p = *map.params();
    let size = r.u32().ok_or_else(format)? as usize;
    let tile = r.u32().ok_or_else(format)? as usize;
    let res = r.f64().ok_or_else(format)?;
    if size != p.size_cells || tile != p.tile_cells || res != p.resolution_m {
        return Err(CheckpointError::Geometry { path: name });
    }
    let tx = r.i64().ok_or_else(format)?;
    let ty = r.i64().ok_or_else(format)?;
    let placed = r.take(1).ok_or_else(format)?[0] != 0;
    let occ = r.take(size * size).ok_or_else(format)?.to_vec();
    let exp = r.take(size * size).ok_or_else(format)?.to_vec();
    let count = r.u32().ok_or_else(format)? as usize;
    let mut archive = HashMap::new();
    for _ in 0..count {
        let x = r.i64().ok_or_else(format)?;
        let y = r.i64().ok_or_else(format)?;
        let t = r.take(2 * tile * tile).ok_or_else(format)?;
        archive.insert((x, y), t.to_vec().into_boxed_slice());
    }
    if r.at != bytes.len() {
        return Err(format());
    }
    map.restore((tx, ty, placed), occ, exp, archive);
    Ok(())
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }
    fn arr<const N: usize>(&mut self) -> Option<[u8; N]> {
        self.take(N)?.try_into().ok()
    }
    fn u32(&mut self) -> Option<u32> {
        self.arr().map(u32::from_le_bytes)
    }
    fn i64(&mut self) -> Option<i64> {
        self.arr().map(i64::from_le_bytes)
    }
    fn f64(&mut self) -> Option<f64> {
        self.arr().map(f64::from_le_bytes)
    }
}
