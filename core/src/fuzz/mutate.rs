//! Seeded byte mutations of a valid file: truncations, bit flips, byte overwrites, inserted, deleted
//! and duplicated spans, digit runs replaced by huge or negative counts, numbers replaced by NaN/inf
//! text, and 4- or 8-byte binary fields overwritten with huge, negative or non-finite values. Each
//! case stacks one to three edits and returns a description that names every edit.

use rand::Rng as _;

use crate::seed::Rng;

/// Replacements of a decimal digit run: counts past u32, u64 and any allocation, and negatives.
const HUGE: [&str; 10] = [
    "4294967295",
    "4294967296",
    "2147483648",
    "1099511627776",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999999",
    "-1",
    "-2147483649",
    "0",
];

/// Replacements of a number token: non-finite text and values past f32.
const NON_FINITE: [&str; 8] = ["nan", "NaN", "inf", "-inf", "Infinity", "1e39", "-1e39", "1e309"];

/// Bytes that mean something to text formats.
const SPECIAL: [u8; 16] =
    [0, 0xff, 0x7f, 0x80, b'\n', b' ', b'-', b'.', b'e', b'0', b'9', b'"', b'{', b'[', b',', b'#'];

/// Little-endian binary values: u32/i32 extremes, a count of 2^20, f32 NaN and inf, u64 max and 2^40.
const BINARY: [&[u8]; 9] = [
    &[0xff, 0xff, 0xff, 0xff],
    &[0x00, 0x00, 0x00, 0x80],
    &[0xff, 0xff, 0xff, 0x7f],
    &[0x00, 0x00, 0x10, 0x00],
    &[0x00, 0x00, 0xc0, 0x7f],
    &[0x00, 0x00, 0x80, 0x7f],
    &[0x00, 0x00, 0x00, 0x00],
    &[0xff; 8],
    &[0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00],
];

/// `input` with one to three seeded edits, and their description.
pub fn mutate(input: &[u8], rng: &mut Rng) -> (Vec<u8>, String) {
    let mut bytes = input.to_vec();
    let edits = match rng.random_range(0..10) {
        0..5 => 1,
        5..8 => 2,
        _ => 3,
    };
    let notes: Vec<String> = (0..edits).map(|_| edit(&mut bytes, rng)).collect();
    (bytes, notes.join("; "))
}

/// Applies one random edit to `b` and describes it.
fn edit(b: &mut Vec<u8>, rng: &mut Rng) -> String {
    if b.is_empty() {
        return insert(b, rng);
    }
    match rng.random_range(0..10) {
        0 => truncate(b, rng),
        1 => flip(b, rng),
        2 => overwrite(b, rng),
        3 => insert(b, rng),
        4 => delete(b, rng),
        5 => duplicate(b, rng),
        6 | 7 => replace_token(b, rng, is_digit, &HUGE).unwrap_or_else(|| flip(b, rng)),
        8 => replace_token(b, rng, is_number, &NON_FINITE).unwrap_or_else(|| flip(b, rng)),
        _ => binary(b, rng),
    }
}

fn truncate(b: &mut Vec<u8>, rng: &mut Rng) -> String {
    let at = rng.random_range(0..b.len());
    b.truncate(at);
    format!("truncate to {at} bytes")
}

fn flip(b: &mut [u8], rng: &mut Rng) -> String {
    let (at, bit) = (rng.random_range(0..b.len()), rng.random_range(0..8));
    b[at] ^= 1 << bit;
    format!("flip bit {bit} of byte {at}")
}

fn overwrite(b: &mut [u8], rng: &mut Rng) -> String {
    let (at, v) = (rng.random_range(0..b.len()), SPECIAL[rng.random_range(0..SPECIAL.len())]);
    b[at] = v;
    format!("byte {at} = {v:#04x}")
}

fn insert(b: &mut Vec<u8>, rng: &mut Rng) -> String {
    let at = rng.random_range(0..=b.len());
    let span: Vec<u8> = (0..rng.random_range(1..=32)).map(|_| rng.random()).collect();
    let n = span.len();
    b.splice(at..at, span);
    format!("insert {n} random bytes at {at}")
}

fn delete(b: &mut Vec<u8>, rng: &mut Rng) -> String {
    let at = rng.random_range(0..b.len());
    let n = rng.random_range(1..=(b.len() - at).min(256));
    b.drain(at..at + n);
    format!("delete bytes {at}..{}", at + n)
}

fn duplicate(b: &mut Vec<u8>, rng: &mut Rng) -> String {
    let from = rng.random_range(0..b.len());
    let n = rng.random_range(1..=(b.len() - from).min(512));
    let to = rng.random_range(0..=b.len());
    let span = b[from..from + n].to_vec();
    b.splice(to..to, span);
    format!("copy bytes {from}..{} to {to}", from + n)
}

fn binary(b: &mut [u8], rng: &mut Rng) -> String {
    let value = BINARY[rng.random_range(0..BINARY.len())];
    let Some(last) = b.len().checked_sub(value.len()) else { return flip(b, rng) };
    let mut at = rng.random_range(0..=last);
    if rng.random_bool(0.5) {
        at -= at % 4;
    }
    b[at..at + value.len()].copy_from_slice(value);
    format!("bytes {at}..{} = {value:02x?}", at + value.len())
}

fn is_digit(c: u8) -> bool {
    c.is_ascii_digit()
}

fn is_number(c: u8) -> bool {
    c.is_ascii_digit() || matches!(c, b'-' | b'+' | b'.' | b'e' | b'E')
}

/// Replaces a random maximal run of `class` bytes that holds a digit with one of `with`; `None`
/// when the input has no such run.
fn replace_token(b: &mut Vec<u8>, rng: &mut Rng, class: fn(u8) -> bool, with: &[&str]) -> Option<String> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let start = i;
        while i < b.len() && class(b[i]) {
            i += 1;
        }
        if b[start..i].iter().any(u8::is_ascii_digit) {
            runs.push(start..i);
        }
        i += usize::from(i == start);
    }
    if runs.is_empty() {
        return None;
    }
    let run = runs.swap_remove(rng.random_range(0..runs.len()));
    let text = with[rng.random_range(0..with.len())];
    let old = String::from_utf8_lossy(&b[run.clone()]).into_owned();
    let at = run.start;
    b.splice(run, text.bytes());
    Some(format!("number {old:?} at byte {at} = {text}"))
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn same_seed_same_mutation_and_every_edit_kind_occurs() {
        let input = b"ply\nelement vertex 8\n0.5 -1e3 2\n\x01\x02\x03\x04\x05\x06\x07\x08".to_vec();
        let run = |seed| mutate(&input, &mut Rng::seed_from_u64(seed));
        assert_eq!(run(7), run(7));
        let notes: Vec<String> = (0..400).map(|s| run(s).1).collect();
        for kind in
            ["truncate", "flip", "byte ", "insert", "delete", "copy", "= 18446744073709551615", "= nan", "bytes "]
        {
            assert!(notes.iter().any(|n| n.contains(kind)), "no {kind:?} edit in 400 cases");
        }
        assert!((0..400).any(|s| run(s).0 != input));
    }

    #[test]
    fn token_replacement_finds_whole_numbers() {
        let mut b = b"count 123 x".to_vec();
        let note = replace_token(&mut b, &mut Rng::seed_from_u64(1), is_digit, &["-1"]).unwrap();
        assert_eq!((b.as_slice(), note.as_str()), (&b"count -1 x"[..], "number \"123\" at byte 6 = -1"));
        assert!(replace_token(&mut b"no digits".to_vec(), &mut Rng::seed_from_u64(1), is_digit, &HUGE).is_none());
    }

    #[test]
    fn empty_input_grows() {
        let (out, note) = mutate(b"", &mut Rng::seed_from_u64(3));
        assert!(!out.is_empty() && note.starts_with("insert"), "{note}");
    }
}
