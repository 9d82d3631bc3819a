//! NPZ archives of a table (what `numpy.savez` writes), streamed in bounded
//! memory.

use std::io::{self, Write};

use super::codec::StoredResult;
use super::error::RenderError;
use super::table::{Table, npy, table_npy_header, write_npy};
use crate::model::fields::Invalid;

/// The column names as an NPY array of fixed-width Unicode strings (`<U{len}`:
/// UTF-32LE code points, zero-padded to the longest name).
fn names_npy(names: &[String]) -> Vec<u8> {
    let width = names
        .iter()
        .map(|c| c.chars().count())
        .max()
        .unwrap_or(0)
        .max(1);
    let mut data = Vec::with_capacity(names.len() * width * 4);
    for name in names {
        let chars: Vec<char> = name.chars().collect();
        for i in 0..width {
            let c = chars.get(i).map_or(0, |&c| c as u32);
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    npy(&format!("<U{width}"), &format!("({},)", names.len()), &data)
}

/// Largest NPZ archive written (ZIP without its 64-bit extension): 4 GiB - 1.
/// Job limits keep tables far below it (at most 50 million LPs, ~400 MB).
const MAX_NPZ_BYTES: usize = u32::MAX as usize;

/// A writer that only counts and checksums what passes through it.
struct Crc {
    hasher: crc32fast::Hasher,
    len: usize,
}

impl Write for Crc {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.hasher.update(buf);
        self.len += buf.len();
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// NPZ (what `numpy.savez` writes, read by `numpy.load`): a ZIP archive of
/// stored (uncompressed) members `data.npy`, the float64 table as `write_npy`,
/// and `columns.npy`, its column names, so the names travel in the body. The
/// table is rendered twice, first for its CRC-32 (the local header precedes
/// the data), so the archive is streamed in bounded memory.
pub(crate) fn write_npz(t: &Table, r: &StoredResult, w: &mut dyn Write) -> Result<(), RenderError> {
    let data_len = table_npy_header(t).len() + t.rows() * t.names().len() * 8;
    let names = names_npy(t.names());
    let size = [("data.npy", data_len), ("columns.npy", names.len())]
        .iter()
        .map(|(n, len)| 76 + 2 * n.len() + len)
        .sum::<usize>()
        + 22;
    if size > MAX_NPZ_BYTES {
        return Err(Invalid::one(
            "?format",
            format!(
                "the NPZ archive would exceed {MAX_NPZ_BYTES} bytes; narrow it with ?muscles= or ?alphas="
            ),
        )
        .into());
    }
    let mut crc = Crc {
        hasher: crc32fast::Hasher::new(),
        len: 0,
    };
    write_npy(t, r, &mut crc)?;
    let data_crc = (crc.hasher.finalize(), crc.len as u32);
    let members: [(&str, (u32, u32)); 2] = [
        ("data.npy", data_crc),
        ("columns.npy", (crc32fast::hash(&names), names.len() as u32)),
    ];
    // ZIP (APPNOTE 6.3): local header + data per member, central directory, end record.
    // DOS time 00:00, date 1980-01-01: archives of equal tables are equal bytes.
    let (time, date) = (0u16, (1 << 5) | 1);
    let mut written = 0usize;
    let mut central = Vec::new();
    for (name, (crc, len)) in members {
        let offset = written as u32;
        let fixed = |sig: u32, central: bool| {
            let mut h = Vec::with_capacity(46);
            h.extend_from_slice(&sig.to_le_bytes());
            if central {
                h.extend_from_slice(&20u16.to_le_bytes()); // version made by
            }
            for v in [20u16, 0, 0, time, date] {
                h.extend_from_slice(&v.to_le_bytes()); // needed, flags, stored, time, date
            }
            for v in [crc, len, len] {
                h.extend_from_slice(&v.to_le_bytes());
            }
            h.extend_from_slice(&(name.len() as u16).to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes()); // extra field length
            h
        };
        let local = fixed(0x0403_4b50, false);
        w.write_all(&local)?;
        w.write_all(name.as_bytes())?;
        if name == "data.npy" {
            write_npy(t, r, w)?;
        } else {
            w.write_all(&names)?;
        }
        written += local.len() + name.len() + len as usize;
        central.extend(fixed(0x0201_4b50, true));
        // Comment length, disk, internal and external attributes, local offset.
        for v in [0u16, 0, 0] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        central.extend_from_slice(&0u32.to_le_bytes());
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let (cd_offset, cd_len) = (written as u32, central.len() as u32);
    w.write_all(&central)?;
    let mut end = Vec::with_capacity(22);
    end.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    let n = members.len() as u16;
    for v in [0u16, 0, n, n] {
        end.extend_from_slice(&v.to_le_bytes());
    }
    end.extend_from_slice(&cd_len.to_le_bytes());
    end.extend_from_slice(&cd_offset.to_le_bytes());
    end.extend_from_slice(&0u16.to_le_bytes()); // comment length
    w.write_all(&end)?;
    Ok(())
}
