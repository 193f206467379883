//! PCL's answers for the conformance tests (tests/filter_pcl.rs, tests/segment_pcl.rs),
//! from two sources: the answers recorded in `tests/data/pcl_reference/` (always checked,
//! so the tests pass on a machine with only the Rust toolchain), and PCL's command-line
//! tools run live when they are on `PATH` (as `.ci/run` installs them).
//!
//! A recorded answer keeps only what the comparison needs (counts, FNV-1a hashes of bit
//! patterns, plane coefficients), beside a hash of the input it was computed on: when the
//! input changes (a simulator or an upstream stage changed), the test fails and says to
//! re-record. [`RECORD_COMMAND`] re-records every answer from the live tools.

// Each of the two test files uses a part of this module.
#![allow(dead_code)]

use livestock_perception::cloud::Cloud;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The one command that re-records every file in `tests/data/pcl_reference/` (it needs
/// PCL's tools: `apt-get install -y --no-install-recommends pcl-tools`).
pub const RECORD_COMMAND: &str =
    "cargo test --release --test filter_pcl --test segment_pcl --test normals_pcl --test mls_pcl --test vfh_pcl --test mesh_pcl -- --ignored";

/// The path of `name` on `PATH`, if it is there.
pub fn tool(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}

/// A 64-bit FNV-1a hash: stable across platforms and Rust versions (unlike std's hasher),
/// so it can be written down.
#[derive(Clone, Copy)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Adds bytes.
    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
        self
    }

    /// Adds a u32, little-endian.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// Adds a u64, little-endian.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// Adds points as the bit patterns of their coordinates.
    pub fn points<'a>(&mut self, points: impl IntoIterator<Item = &'a [f32; 3]>) -> &mut Self {
        for p in points {
            for v in p {
                self.u32(v.to_bits());
            }
        }
        self
    }

    /// The hash.
    pub fn get(&self) -> u64 {
        self.0
    }
}

/// The identity of an input cloud: its shape and the bit patterns of every point (NaN
/// included), in order.
pub fn cloud_hash(cloud: &Cloud) -> u64 {
    Fnv::default()
        .u32(cloud.width())
        .u32(cloud.height())
        .points(cloud.points())
        .get()
}

/// A hash of a sequence of indices (a cluster, sorted).
pub fn indices_hash(indices: &[usize]) -> u64 {
    let mut h = Fnv::default();
    h.u64(indices.len() as u64);
    for &i in indices {
        h.u64(i as u64);
    }
    h.get()
}

/// What a test keeps of one PCL answer: a line of text (no `|`, no newline) and back.
pub trait Answer: Sized {
    /// The answer as one line.
    fn encode(&self) -> String;
    /// Parses [`Answer::encode`]'s line.
    fn decode(line: &str) -> Result<Self, String>;
}

/// Where an answer came from, for the failure messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// From `tests/data/pcl_reference/`.
    Recorded,
    /// From PCL's tools, run now.
    Live,
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Source::Recorded => "recorded PCL",
            Source::Live => "live PCL",
        })
    }
}

struct Entry {
    input: u64,
    answer: String,
}

/// The recorded answers of one test (one file), and whether PCL's tools run live.
pub struct Book {
    name: String,
    path: PathBuf,
    recording: bool,
    live: bool,
    recorded: BTreeMap<String, Entry>,
    written: Vec<String>,
}

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pcl_reference")
}

impl Book {
    /// The answers recorded for test `name` (`tests/data/pcl_reference/NAME.txt`); PCL is
    /// also asked live when every one of `tools` is on `PATH`.
    pub fn open(name: &str, tools: &[&str]) -> Book {
        let path = dir().join(format!("{name}.txt"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}: PCL's answers for this test are not recorded; record them with `{RECORD_COMMAND}`",
                path.display()
            )
        });
        let mut recorded = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            let bad = || {
                panic!(
                    "{}:{}: not `case | input HASH | answer`",
                    path.display(),
                    n + 1
                )
            };
            let mut parts = line.split(" | ");
            let (Some(key), Some(input), Some(answer), None) =
                (parts.next(), parts.next(), parts.next(), parts.next())
            else {
                bad()
            };
            let Some(input) = input
                .strip_prefix("input ")
                .and_then(|h| u64::from_str_radix(h, 16).ok())
            else {
                bad()
            };
            let entry = Entry {
                input,
                answer: answer.to_string(),
            };
            if recorded.insert(key.to_string(), entry).is_some() {
                panic!("{}:{}: case `{key}` twice", path.display(), n + 1);
            }
        }
        let live = tools.iter().all(|t| tool(t).is_some());
        eprintln!(
            "{name}: checking against PCL's recorded answers ({}){}",
            path.display(),
            if live {
                " and against PCL's tools, live"
            } else {
                "; PCL's tools are not on PATH, so not live"
            }
        );
        Book {
            name: name.to_string(),
            path,
            recording: false,
            live,
            recorded,
            written: Vec::new(),
        }
    }

    /// A book that records test `name`'s answers from the live tools (all of `tools` must
    /// be on `PATH`); [`Book::finish`] writes them.
    pub fn record(name: &str, tools: &[&str]) -> Book {
        for t in tools {
            assert!(
                tool(t).is_some(),
                "recording PCL's answers needs {t} on PATH: apt-get install -y --no-install-recommends pcl-tools"
            );
        }
        Book {
            name: name.to_string(),
            path: dir().join(format!("{name}.txt")),
            recording: true,
            live: true,
            recorded: BTreeMap::new(),
            written: Vec::new(),
        }
    }

    /// PCL's answers for case `key` on an input whose [`cloud_hash`] (or other identity)
    /// is `input`: the recorded one (unless recording) and, when the tools are on `PATH`,
    /// the one `live` computes with them.
    pub fn answers<A: Answer>(
        &mut self,
        key: &str,
        input: u64,
        live: impl FnOnce() -> A,
    ) -> Vec<(Source, A)> {
        assert!(
            !key.contains('|') && !key.contains('\n'),
            "case names have no `|`"
        );
        let mut out = Vec::new();
        if !self.recording {
            let entry = self.recorded.get(key).unwrap_or_else(|| {
                panic!(
                    "{}: no recorded answer for case `{key}`; record with `{RECORD_COMMAND}`",
                    self.path.display()
                )
            });
            assert!(
                entry.input == input,
                "{}: case `{key}`: the input is not the one PCL's answer was recorded on \
                 (input hash {input:016x}, recorded {:016x}): a simulator or an upstream stage \
                 changed its output; re-record with `{RECORD_COMMAND}` (needs pcl-tools)",
                self.path.display(),
                entry.input
            );
            let answer = A::decode(&entry.answer).unwrap_or_else(|e| {
                panic!("{}: case `{key}`: {e}", self.path.display());
            });
            out.push((Source::Recorded, answer));
        }
        if self.live {
            let answer = live();
            if self.recording {
                self.written
                    .push(format!("{key} | input {input:016x} | {}", answer.encode()));
            }
            out.push((Source::Live, answer));
        }
        out
    }

    /// When recording, writes the file (with a header saying where it came from).
    pub fn finish(self) {
        if !self.recording {
            return;
        }
        let version = Command::new("dpkg-query")
            .args(["-W", "-f", "${Version}", "pcl-tools"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap_or_else(|| "unknown version".into());
        let mut text = format!(
            "# PCL's answers for the `{}` conformance test, recorded from pcl-tools {version}.\n\
             # Re-record all with: {RECORD_COMMAND}\n\
             # case | input: FNV-1a hash of the input cloud | PCL's answer\n",
            self.name
        );
        for line in &self.written {
            text.push_str(line);
            text.push('\n');
        }
        std::fs::create_dir_all(dir()).expect("creates tests/data/pcl_reference");
        std::fs::write(&self.path, text)
            .unwrap_or_else(|e| panic!("writing {}: {e}", self.path.display()));
        eprintln!(
            "recorded {} answers in {}",
            self.written.len(),
            self.path.display()
        );
    }
}

/// Parses `word VALUE` pairs (`count 12 bits 00ff...`) into a map.
pub fn fields(line: &str) -> Result<BTreeMap<&str, &str>, String> {
    let words: Vec<&str> = line.split_whitespace().collect();
    if !words.len().is_multiple_of(2) {
        return Err(format!("`{line}` is not `name value` pairs"));
    }
    Ok(words.chunks(2).map(|w| (w[0], w[1])).collect())
}

/// The value of field `name`, parsed.
pub fn field<T: std::str::FromStr>(map: &BTreeMap<&str, &str>, name: &str) -> Result<T, String> {
    let v = map.get(name).ok_or_else(|| format!("no `{name}`"))?;
    v.parse().map_err(|_| format!("bad `{name}`: {v}"))
}

/// A hash field, written as 16 hex digits.
pub fn hash_field(map: &BTreeMap<&str, &str>, name: &str) -> Result<u64, String> {
    let v = map.get(name).ok_or_else(|| format!("no `{name}`"))?;
    u64::from_str_radix(v, 16).map_err(|_| format!("bad `{name}`: {v}"))
}

const BASE64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Bytes as base64 (standard alphabet, no padding).
pub fn base64(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &b)| n | u32::from(b) << (16 - 8 * i));
        for i in 0..=chunk.len() {
            out.push(char::from(BASE64[(n >> (18 - 6 * i) & 63) as usize]));
        }
    }
    out
}

/// [`base64`] back to bytes.
pub fn unbase64(text: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    for chunk in text.as_bytes().chunks(4) {
        if chunk.len() == 1 {
            return Err("base64 of a bad length".into());
        }
        let mut n = 0u32;
        for (i, c) in chunk.iter().enumerate() {
            let v = BASE64
                .iter()
                .position(|b| b == c)
                .ok_or_else(|| format!("`{}` is not base64", char::from(*c)))?;
            n |= (v as u32) << (18 - 6 * i);
        }
        for i in 0..chunk.len() - 1 {
            out.push((n >> (16 - 8 * i)) as u8);
        }
    }
    Ok(out)
}

/// Coordinates checked to a tolerance without keeping them: each value is placed in a
/// cell of a grid of spacing `4 * tolerance`, on the one of two grids (offset by half a
/// spacing) that leaves it at least `tolerance` from the cell's edges. What is kept is one
/// bit per value (which grid) and a hash of the cells. Any value within `tolerance` of
/// the original falls in the same cell, so the hash matches; a hash that matches means
/// every value is in its original's cell, within `4 * tolerance` of it.
pub struct ToleranceHash {
    /// The hash of every value's cell, in order.
    pub cells: u64,
    /// Which grid each value uses, a bit per value (least significant first).
    pub grids: Vec<u8>,
}

impl ToleranceHash {
    /// The cells of `values` for `tolerance`.
    pub fn of(values: impl IntoIterator<Item = f32>, tolerance: f64) -> ToleranceHash {
        let spacing = 4.0 * tolerance;
        let mut h = Fnv::default();
        let mut grids = Vec::new();
        for (i, v) in values.into_iter().enumerate() {
            let x = f64::from(v) / spacing;
            let frac = x - x.floor();
            let grid = !(0.25..=0.75).contains(&frac);
            if i % 8 == 0 {
                grids.push(0);
            }
            if grid {
                if let Some(last) = grids.last_mut() {
                    *last |= 1 << (i % 8);
                }
            }
            let cell = if grid { (x - 0.5).floor() } else { x.floor() };
            h.u64(cell as i64 as u64);
        }
        ToleranceHash {
            cells: h.get(),
            grids,
        }
    }

    /// Whether every one of `values` is in the cell its original was in (so within
    /// `4 * tolerance` of it; always when within `tolerance`).
    pub fn matches(&self, values: impl IntoIterator<Item = f32>, tolerance: f64) -> bool {
        let spacing = 4.0 * tolerance;
        let mut h = Fnv::default();
        for (i, v) in values.into_iter().enumerate() {
            let Some(bits) = self.grids.get(i / 8) else {
                return false;
            };
            let x = f64::from(v) / spacing;
            let cell = if bits >> (i % 8) & 1 == 1 {
                (x - 0.5).floor()
            } else {
                x.floor()
            };
            h.u64(cell as i64 as u64);
        }
        h.get() == self.cells
    }
}

#[test]
fn base64_round_trips() {
    for n in 0..10 {
        let bytes: Vec<u8> = (0..n).map(|i| (i * 77 + 5) as u8).collect();
        assert_eq!(unbase64(&base64(&bytes)), Ok(bytes));
    }
    assert_eq!(base64(b"Man"), "TWFu");
    assert!(unbase64("TW*u").is_err());
}

#[test]
fn tolerance_hash_passes_within_the_tolerance_and_fails_four_times_off() {
    let tol = 1e-5;
    let values: Vec<f32> = (0..3000)
        .map(|i| ((i as f32) * 0.737).sin() * 3.0)
        .collect();
    let hash = ToleranceHash::of(values.iter().copied(), tol);
    for nudge in [0.0, 0.9e-5, -0.9e-5] {
        let near = values.iter().map(|v| v + nudge);
        assert!(hash.matches(near, tol), "a nudge of {nudge} passes");
    }
    for i in [0, 1234, 2999] {
        for off in [4.1e-5, -4.1e-5, 1e-3] {
            let mut far = values.clone();
            far[i] += off;
            assert!(!hash.matches(far, tol), "value {i} {off} off fails");
        }
    }
    assert!(
        !hash.matches(values[..2999].iter().copied(), tol),
        "one value short fails"
    );
}
