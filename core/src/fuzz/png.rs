//! PNG chunk checksums for the fuzz tests: a mutated PNG whose CRCs are recomputed gets past the
//! decoder's checksum test to the chunk, inflate and filter code behind it.

/// CRC-32 (ISO-HDLC, the PNG chunk checksum, ISO 15948 Annex D) of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    !bytes.iter().fold(!0u32, |crc, &b| {
        (0..8).fold(crc ^ u32::from(b), |c, _| if c & 1 == 1 { (c >> 1) ^ 0xedb8_8320 } else { c >> 1 })
    })
}

/// `png` with the CRC of each complete chunk recomputed (the signature and a cut last chunk kept).
pub fn fix_crcs(mut png: Vec<u8>) -> Vec<u8> {
    let mut at = 8;
    while let Some(len) = png.get(at..at + 4).map(|l| u32::from_be_bytes([l[0], l[1], l[2], l[3]]) as usize) {
        let Some(end) = (at + 8).checked_add(len).filter(|&e| e + 4 <= png.len()) else { break };
        let crc = crc32(&png[at + 4..end]);
        png[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
    png
}

/// A PNG of one chunk per `(kind, data)` after the signature, each with its CRC.
pub fn png_of(chunks: &[(&[u8; 4], &[u8])]) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    for (kind, data) in chunks {
        out.extend((data.len() as u32).to_be_bytes());
        let start = out.len();
        out.extend(*kind);
        out.extend(*data);
        let crc = crc32(&out[start..]);
        out.extend(crc.to_be_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value_and_fixing_a_valid_png_changes_nothing() {
        assert_eq!(crc32(b"123456789"), 0xcbf4_3926, "the CRC-32 check value");
        let ihdr = [0, 0, 0, 1, 0, 0, 0, 1, 8, 0, 0, 0, 0];
        let png = png_of(&[(b"IHDR", &ihdr), (b"IEND", &[])]);
        assert_eq!(fix_crcs(png.clone()), png);
        let mut broken = png.clone();
        broken[29] ^= 1;
        assert_eq!(fix_crcs(broken), png);
        assert_eq!(fix_crcs(png[..20].to_vec()), png[..20], "a cut chunk is kept");
    }
}
