//! The Huffman coder of OpenEXR's PIZ compression (`hufCompress` in OpenEXR's `ImfHuf.cpp`), the
//! same stream the `exr` crate and OpenEXR write and read, built for speed: code lengths from
//! one sort and the two-queue construction instead of a binary heap and linked lists walked at
//! every merge, and bits gathered 32 at a time instead of written to a cursor byte by byte. The
//! `exr` crate's coder was the largest single cost of an ingest (a fifth of its CPU time).
//!
//! The stream: five little-endian `u32`s (the smallest and largest symbol coded, the packed
//! table's length in bytes, the data's length in bits, 0), the table of code lengths (6 bits
//! each, runs of unused symbols shortened), then the codes, most significant bit first. A run
//! of up to 255 repeats of a symbol may be coded as the symbol, a pseudo-symbol one past the
//! largest, and the run's length in 8 bits.

/// Symbols are 16-bit, plus the run pseudo-symbol.
const TABLE_SIZE: usize = (1 << 16) + 1;
/// The longest code OpenEXR's table can describe (lengths 59–63 mark runs of unused symbols).
const LONGEST_CODE: u8 = 58;
const SHORT_ZEROCODE_RUN: u64 = 59;
const LONG_ZEROCODE_RUN: u64 = 63;
const SHORTEST_LONG_RUN: u64 = 2 + LONG_ZEROCODE_RUN - SHORT_ZEROCODE_RUN;
const LONGEST_LONG_RUN: u64 = 255 + SHORTEST_LONG_RUN;

/// `data` Huffman-coded (empty for no data), or `None` past 2³² symbols or if a code would be
/// longer than OpenEXR allows (neither seen in practice).
pub(super) fn compress(data: &[u16]) -> Option<Vec<u8>> {
    if data.is_empty() {
        return Some(Vec::new());
    }
    // Frequencies are counted in `u32` (a block holds a few million words).
    u32::try_from(data.len()).ok()?;
    let mut frequencies = vec![0u32; TABLE_SIZE];
    for &v in data {
        frequencies[usize::from(v)] += 1;
    }
    let first = frequencies.iter().position(|f| *f > 0)?;
    let last = frequencies.iter().rposition(|f| *f > 0)?;
    // The run pseudo-symbol, one past the largest, is always in the table.
    let run_symbol = last + 1;
    frequencies[run_symbol] = 1;
    let lengths = code_lengths(&frequencies[first..=run_symbol])?;
    let mut codes = vec![0u64; TABLE_SIZE];
    codes[first..=run_symbol].copy_from_slice(&canonical_codes(&lengths));

    let mut out = Vec::with_capacity(data.len());
    out.resize(20, 0);
    let mut table = Bits::new(out);
    pack_table(&codes, first, run_symbol, &mut table);
    let (out, _) = table.finish();
    let table_length = out.len() - 20;
    let mut bits = Bits::new(out);
    let pairs = lengths.iter().all(|l| *l <= PAIRED_CODE);
    encode(&codes, data, run_symbol, pairs, &mut bits);
    let (mut out, bit_count) = bits.finish();
    let data_bits = bit_count - 8 * (20 + table_length) as u64;
    let header = [first as u32, run_symbol as u32, table_length as u32, u32::try_from(data_bits).ok()?, 0];
    for (k, word) in header.iter().enumerate() {
        out[4 * k..4 * k + 4].copy_from_slice(&word.to_le_bytes());
    }
    Some(out)
}

/// The Huffman code lengths of symbols with these `frequencies` (0 for an unused one), `None`
/// past [`LONGEST_CODE`]. Leaves sorted by frequency, merged smallest first from two queues
/// (leaves, and the merged nodes, which are made in order of weight), each node's depth its
/// parent's plus one.
fn code_lengths(frequencies: &[u32]) -> Option<Vec<u8>> {
    let leaves: Vec<(u32, u32)> =
        frequencies.iter().enumerate().filter(|(_, f)| **f > 0).map(|(s, f)| (*f, s as u32)).collect();
    let leaves = by_frequency(leaves);
    let mut lengths = vec![0u8; frequencies.len()];
    let n = leaves.len();
    if n == 1 {
        lengths[leaves[0].1 as usize] = 1;
        return Some(lengths);
    }
    // Nodes 0..n are the leaves, n.. the merged ones in the order they are made. Each queue's
    // next weight past its end reads as `u64::MAX`, so the smaller of the two heads is a
    // select, not a branch (on a block of noise the heads' order is a coin toss).
    let mut leaf_weight: Vec<u64> = leaves.iter().map(|(f, _)| u64::from(*f)).collect();
    leaf_weight.push(u64::MAX);
    let mut node_weight = vec![u64::MAX; n];
    let mut parent = vec![0u32; 2 * n - 1];
    let (mut next_leaf, mut next_node) = (0usize, 0usize);
    for made in 0..n - 1 {
        let mut smallest = || {
            let (leaf, node) = (leaf_weight[next_leaf], node_weight[next_node]);
            let take_leaf = leaf <= node;
            let index = if take_leaf { next_leaf } else { n + next_node };
            next_leaf += usize::from(take_leaf);
            next_node += usize::from(!take_leaf);
            (index, leaf.min(node))
        };
        let ((a, weight_a), (b, weight_b)) = (smallest(), smallest());
        node_weight[made] = weight_a + weight_b;
        parent[a] = (n + made) as u32;
        parent[b] = (n + made) as u32;
    }
    let mut depth = vec![0u8; 2 * n - 1];
    for node in (0..2 * n - 2).rev() {
        depth[node] = depth[parent[node] as usize].checked_add(1)?;
    }
    if depth[..n].iter().any(|d| *d > LONGEST_CODE) {
        return None;
    }
    for (leaf, (_, symbol)) in leaves.iter().enumerate() {
        lengths[*symbol as usize] = depth[leaf];
    }
    Some(lengths)
}

/// `leaves` (frequency, symbol) in symbol order, sorted by frequency then symbol: a stable radix
/// sort on the frequency's bytes, skipping a byte every leaf shares. A block of noisy floats
/// uses all 65 536 symbols; `sort_unstable` took 1.7 ms of the block's 14 ms.
fn by_frequency(leaves: Vec<(u32, u32)>) -> Vec<(u32, u32)> {
    let (mut from, mut to) = (leaves, Vec::new());
    for shift in [0, 8, 16, 24] {
        let digit = |frequency: u32| (frequency >> shift) as usize & 255;
        let mut count = [0usize; 256];
        for &(frequency, _) in &from {
            count[digit(frequency)] += 1;
        }
        if count.contains(&from.len()) {
            continue;
        }
        let mut start = 0;
        for c in count.iter_mut() {
            (*c, start) = (start, start + *c);
        }
        to.resize(from.len(), (0, 0));
        for &leaf in &from {
            let slot = &mut count[digit(leaf.0)];
            to[*slot] = leaf;
            *slot += 1;
        }
        std::mem::swap(&mut from, &mut to);
    }
    from
}

/// Canonical codes for these lengths as OpenEXR assigns them (`hufCanonicalCodeTable`): longer
/// codes numerically first, codes of one length increasing with the symbol. Each entry is
/// `code << 6 | length` (0 for an unused symbol).
fn canonical_codes(lengths: &[u8]) -> Vec<u64> {
    let mut count = [0u64; LONGEST_CODE as usize + 1];
    for &l in lengths {
        count[usize::from(l)] += 1;
    }
    let mut start = [0u64; LONGEST_CODE as usize + 1];
    let mut code = 0u64;
    for l in (1..=LONGEST_CODE as usize).rev() {
        start[l] = code;
        code = (code + count[l]) >> 1;
    }
    lengths
        .iter()
        .map(|&l| {
            if l == 0 {
                return 0;
            }
            let code = start[usize::from(l)];
            start[usize::from(l)] += 1;
            code << 6 | u64::from(l)
        })
        .collect()
}

/// Bits written most significant first, without a branch per code: they gather at the top of a
/// word, which is stored whole after every code (8 bytes, of which the output then keeps the
/// complete ones). A branch on "32 bits are due" was taken at random on noisy data, and each
/// misprediction waited again for the next code's table lookup.
struct Bits {
    out: Vec<u8>,
    /// Bytes of `out` complete; `pending`'s top `count` bits (`count` < 8) follow them.
    complete: usize,
    pending: u64,
    count: u32,
}

impl Bits {
    /// Bits appended to `out`.
    fn new(out: Vec<u8>) -> Self {
        Bits { complete: out.len(), out, pending: 0, count: 0 }
    }

    /// Room for `bytes` more bytes: [`Bits::put`] writes whole words without checking, so that
    /// its state stays in registers through a run of codes (a grow in every `put` made the
    /// compiler keep it in memory, a store and a load on every code's path).
    #[inline(always)]
    fn reserve(&mut self, bytes: usize) {
        if self.complete + bytes + 8 > self.out.len() {
            self.grow(bytes);
        }
    }

    #[cold]
    fn grow(&mut self, bytes: usize) {
        let wanted = (self.complete + bytes + 8).max(2 * self.out.len() + 64);
        self.out.resize(wanted, 0);
    }

    /// The low `length` bits of `bits` (any higher bits 0), into the room [`Bits::reserve`] made.
    #[inline(always)]
    fn put(&mut self, length: u32, bits: u64) {
        if length > 56 {
            return self.put_long(length, bits);
        }
        // `count` + `length` ≤ 63; a `length` of 0 comes only with `bits` 0, for which the
        // wrapped shift is still 0.
        self.pending |= bits.wrapping_shl(64 - self.count - length);
        self.count += length;
        self.out[self.complete..self.complete + 8].copy_from_slice(&self.pending.to_be_bytes());
        let bytes = self.count >> 3;
        self.complete += bytes as usize;
        self.pending = self.pending.wrapping_shl(8 * bytes);
        self.count &= 7;
    }

    #[cold]
    fn put_long(&mut self, length: u32, bits: u64) {
        self.put(length - 32, bits >> 32);
        self.put(32, bits & 0xffff_ffff);
    }

    #[inline(always)]
    fn code(&mut self, entry: u64) {
        self.put((entry & 63) as u32, entry >> 6);
    }

    /// The bytes, the last one padded with zeros, and how many bits were written in all.
    fn finish(mut self) -> (Vec<u8>, u64) {
        let total = 8 * self.complete as u64 + u64::from(self.count);
        self.reserve(0);
        self.put(0, 0);
        self.out.truncate(self.complete + usize::from(self.count > 0));
        (self.out, total)
    }
}

/// The code lengths of symbols `first..=last`, 6 bits each, runs of unused symbols shortened
/// (`hufPackEncTable`).
fn pack_table(codes: &[u64], first: usize, last: usize, out: &mut Bits) {
    let length = |s: usize| codes[s] & 63;
    let mut symbol = first;
    while symbol <= last {
        out.reserve(2);
        let l = length(symbol);
        if l == 0 {
            let mut run = 1u64;
            while symbol < last && run < LONGEST_LONG_RUN && length(symbol + 1) == 0 {
                symbol += 1;
                run += 1;
            }
            if run >= 2 {
                if run >= SHORTEST_LONG_RUN {
                    out.put(6, LONG_ZEROCODE_RUN);
                    out.put(8, run - SHORTEST_LONG_RUN);
                } else {
                    out.put(6, SHORT_ZEROCODE_RUN + run - 2);
                }
                symbol += 1;
                continue;
            }
        }
        out.put(6, l);
        symbol += 1;
    }
}

/// Codes at most this long are written two at a time (two fit [`Bits::put`]'s 56 bits).
const PAIRED_CODE: u8 = 28;

/// The codes of `data`, runs of a symbol coded with the run pseudo-symbol where that is shorter
/// (`hufEncode`, `sendCode`). The codes are looked up a chunk of symbols ahead of the bit
/// writer: the table (half a megabyte) misses the cache on noisy data, and inline each lookup
/// waited behind the writer; a chunk's lookups are independent loads the CPU overlaps. With
/// `pairs` (no code longer than [`PAIRED_CODE`]), a chunk without a repeat (nearly every chunk
/// of noisy data, where one word in a thousand repeats its neighbour) is written two codes at a
/// time, half the writer's dependent steps, the same bits.
fn encode(codes: &[u64], data: &[u16], run_symbol: usize, pairs: bool, out: &mut Bits) {
    const CHUNK: usize = 256;
    let run_code = codes[run_symbol];
    let mut looked_up = [0u64; CHUNK];
    let (mut symbol, mut code, mut repeats) = (data[0], codes[usize::from(data[0])], 0u64);
    // A chunk's codes, and the run carried into it, take at most two chunks of the longest code.
    const ROOM: usize = 2 * CHUNK * LONGEST_CODE as usize / 8 + 2;
    for chunk in data[1..].chunks(CHUNK) {
        out.reserve(ROOM);
        for (entry, value) in looked_up.iter_mut().zip(chunk) {
            *entry = codes[usize::from(*value)];
        }
        let last = chunk.len() - 1;
        if pairs && chunk[0] != symbol && chunk[..last].iter().zip(&chunk[1..]).filter(|(a, b)| a == b).count() == 0 {
            // Each value differs from the one before: the carried symbol's run ends here, and
            // every value but the last is sent once.
            send(code, repeats, run_code, out);
            let once = &looked_up[..last];
            for pair in once.chunks_exact(2) {
                let (a, b) = (pair[0], pair[1]);
                out.put(((a & 63) + (b & 63)) as u32, (a >> 6) << (b & 63) | b >> 6);
            }
            if last % 2 == 1 {
                out.code(once[last - 1]);
            }
            (symbol, code, repeats) = (chunk[last], looked_up[last], 0);
            continue;
        }
        for (&value, &entry) in chunk.iter().zip(&looked_up) {
            if value == symbol && repeats < 255 {
                repeats += 1;
            } else {
                send(code, repeats, run_code, out);
                (symbol, code, repeats) = (value, entry, 0);
            }
        }
    }
    out.reserve(ROOM);
    send(code, repeats, run_code, out);
}

/// `repeats + 1` times the symbol of `code`: as the symbol, the run code and the count where
/// that is shorter.
#[inline(always)]
fn send(code: u64, repeats: u64, run_code: u64, out: &mut Bits) {
    let length = code & 63;
    if length + (run_code & 63) + 8 < length * repeats {
        out.code(code);
        out.code(run_code);
        out.put(8, repeats);
    } else {
        for _ in 0..=repeats {
            out.code(code);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Kraft's equality: a complete prefix code's lengths sum `2^-l` to exactly 1.
    #[test]
    fn code_lengths_form_a_complete_prefix_code_of_least_total_length() {
        let mut rng = Rng(3);
        for symbols in [2usize, 3, 17, 1000, 40_000] {
            let frequencies: Vec<u32> =
                (0..symbols).map(|_| if rng.uniform() < 0.2 { 0 } else { 1 + (rng.uniform() * 1e4) as u32 }).collect();
            let frequencies: Vec<u32> =
                if frequencies.iter().filter(|f| **f > 0).count() < 2 { vec![1, 2] } else { frequencies };
            let lengths = code_lengths(&frequencies).unwrap();
            let kraft: f64 = lengths.iter().filter(|l| **l > 0).map(|l| 0.5f64.powi(i32::from(*l))).sum();
            assert!((kraft - 1.0).abs() < 1e-12, "{symbols} symbols: Kraft sum {kraft}");
            assert!(frequencies.iter().zip(&lengths).all(|(f, l)| (*f > 0) == (*l > 0)));
            // Huffman's total length: the sum of every merged weight (an independent count).
            let mut weights: Vec<u64> = frequencies.iter().filter(|f| **f > 0).map(|f| u64::from(*f)).collect();
            let mut merged = 0u64;
            while weights.len() > 1 {
                weights.sort_unstable_by(|a, b| b.cmp(a));
                let (a, b) = (weights.pop().unwrap(), weights.pop().unwrap());
                merged += a + b;
                weights.push(a + b);
            }
            let total: u64 = frequencies.iter().zip(&lengths).map(|(f, l)| u64::from(*f) * u64::from(*l)).sum();
            assert_eq!(total, merged, "{symbols} symbols");
        }
    }

    #[test]
    fn canonical_codes_are_prefix_free() {
        let lengths = code_lengths(&[5, 0, 9, 12, 13, 1, 16, 45, 0, 2]).unwrap();
        let codes = canonical_codes(&lengths);
        let used: Vec<(u64, u64)> = codes.iter().filter(|c| **c != 0).map(|c| (c >> 6, c & 63)).collect();
        for (i, (a, la)) in used.iter().enumerate() {
            for (b, lb) in used.iter().skip(i + 1) {
                let shorter = (*la).min(*lb);
                assert_ne!(a >> (la - shorter), b >> (lb - shorter), "one code is a prefix of another");
            }
        }
    }

    /// The radix sort orders leaves as a comparison sort of (frequency, symbol) does: ties
    /// by symbol, frequencies spanning every byte, and ones sharing some bytes (skipped passes).
    #[test]
    fn leaves_sort_by_frequency_then_symbol() {
        let mut rng = Rng(5);
        for (count, largest) in [(1usize, 9u64), (2, 1), (300, 4), (5000, 300), (70_000, 1 << 20), (20_000, 1 << 32)] {
            let leaves: Vec<(u32, u32)> = (0..count).map(|s| (rng.below(largest) as u32 | 0x0100, s as u32)).collect();
            let mut expected = leaves.clone();
            expected.sort_unstable();
            assert_eq!(by_frequency(leaves), expected, "{count} leaves below {largest}");
        }
    }

    /// Codes written two at a time are the bits written one at a time: on data with runs of
    /// every length (to past the longest run code), chunks with and without repeats, odd
    /// lengths, and the longest codes that may be paired.
    #[test]
    fn paired_codes_are_the_same_bits_as_single_ones() {
        let mut rng = Rng(11);
        let cases =
            [(2u64, 1usize, 0.02), (40, 257, 0.02), (3000, 10_001, 0.001), (60_000, 50_000, 0.001), (7, 3, 0.0)];
        for (symbols, length, runs) in cases {
            let mut data: Vec<u16> = Vec::with_capacity(length);
            while data.len() < length {
                let value = rng.below(symbols) as u16;
                let repeats = if rng.uniform() < runs { rng.below(600) as usize } else { 1 };
                data.extend(std::iter::repeat_n(value, repeats.min(length - data.len())));
            }
            let mut frequencies = vec![0u32; usize::from(*data.iter().max().unwrap()) + 2];
            data.iter().for_each(|v| frequencies[usize::from(*v)] += 1);
            *frequencies.last_mut().unwrap() = 1;
            let lengths = code_lengths(&frequencies).unwrap();
            assert!(lengths.iter().all(|l| *l <= PAIRED_CODE));
            let codes = canonical_codes(&lengths);
            let written = |pairs: bool| {
                let mut bits = Bits::new(Vec::new());
                encode(&codes, &data, frequencies.len() - 1, pairs, &mut bits);
                bits.finish()
            };
            assert_eq!(written(true), written(false), "{symbols} symbols, {length} words");
        }
    }
}
