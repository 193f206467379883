//! The model library: labelled VFH signatures, its file format, and the nearest-neighbour
//! search the classifier asks it.
//!
//! # File format (`livestock_perception/vfh_library`, version 1)
//!
//! UTF-8 text, one record a line; `#` starts a comment line. The header, in this order:
//!
//! ```text
//! format livestock_perception/vfh_library
//! version 1
//! bins 308
//! normal_radius_m 0.05
//! viewpoint camera
//! entries 2
//! ```
//!
//! - `bins`: the signature length (`VFHSignature308`: PCL's layout, see [`mod@super::vfh`],
//!   with PCL's default normalisation);
//! - `normal_radius_m`: the radius of the normal estimation the signatures were made with
//!   (PCL `setRadiusSearch`); the classifier estimates normals the same way;
//! - `viewpoint camera`: normals were flipped towards, and the viewpoint component taken
//!   from, the camera that saw the cluster (in the segmenter's ground frame: `(0, 0, h)`,
//!   h the camera's height);
//! - `entries`: how many `entry` lines follow.
//!
//! Then one line per signature, six tab-separated columns:
//!
//! ```text
//! entry <species> <class> <top_m> <source> <view> <308 space-separated bins>
//! ```
//!
//! `top_m` is the cluster's highest point above the ground, metres (the segmenter's
//! ground frame: z up, ground z = 0); `species` is `cattle`, `sheep` or `-` (not an animal); `class` is `animal` for the
//! animal to measure, anything else (`wall`, `gate`, `stall_bar`, `person`, `bale`,
//! `feed_bin`, `occluded_animal`, `floor`, ...) for a cluster to reject; `source` and
//! `view` are free text without tabs (where the cluster came from, and how it was seen).
//! Bins are decimal numbers. A reader rejects another format name, a newer version, a
//! wrong bin count, a count of entries that does not match, and non-finite bins, naming
//! the line.
//!
//! # Search
//!
//! L1 (Manhattan) distance between signatures, plus `size_weight` times the difference
//! of `top_m` (VFH is blind to scale; the height tells a lamb from a cow and a wall from
//! either), the k nearest ([`Library::nearest`]). Two exact searches give the same
//! neighbours: a linear scan ([`Search::Linear`]) and a kiddo k-d tree over the 309
//! dimensions ([`Search::KdTree`]). `vfh_library bench`
//! times both on a library; see the README for which is faster at the shipped size.

use super::vfh::{Vfh, VFH_LEN};
use kiddo::{ImmutableKdTree, Manhattan};
use std::fmt::Write as _;
use std::num::NonZero;
use thiserror::Error;

/// The format name on the first record line.
pub const FORMAT: &str = "livestock_perception/vfh_library";
/// The version written (and the newest read).
pub const VERSION: u32 = 1;

/// The class name of the animal to measure.
pub const ANIMAL: &str = "animal";

/// One labelled signature.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// `cattle`, `sheep`, or `None` for a non-animal.
    pub species: Option<String>,
    /// `animal`, or the kind of thing to reject.
    pub class: String,
    /// Where the cluster came from.
    pub source: String,
    /// How it was seen.
    pub view: String,
    /// The cluster's highest point above the ground, metres.
    pub top_m: f32,
    /// The signature.
    pub signature: Vfh,
}

impl Entry {
    /// True for the animal class.
    pub fn is_animal(&self) -> bool {
        self.class == ANIMAL
    }
}

/// Library problems: reading, writing, content.
#[derive(Debug, Error)]
pub enum LibraryError {
    /// A line that does not parse.
    #[error("library line {line}: {problem}")]
    Parse {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// A header record missing.
    #[error("library header has no `{0}` record")]
    MissingHeader(&'static str),
    /// A library without entries cannot classify anything.
    #[error("the library has no entries")]
    Empty,
    /// An entry field holds a tab or newline, or is empty.
    #[error("entry {index}: {field} `{value}` must be non-empty and hold no tab or newline (species and class: no space)")]
    BadField {
        /// Entry index.
        index: usize,
        /// Which field.
        field: &'static str,
        /// Its value.
        value: String,
    },
    /// The k-d tree could not be built.
    #[error("building the k-d tree: {0}")]
    Tree(String),
}

/// Which exact search to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Search {
    /// Scan every entry.
    #[default]
    Linear,
    /// A kiddo k-d tree over the 308 dimensions.
    KdTree,
}

impl std::str::FromStr for Search {
    type Err = String;
    fn from_str(s: &str) -> Result<Search, String> {
        match s {
            "linear" => Ok(Search::Linear),
            "kdtree" => Ok(Search::KdTree),
            _ => Err(format!("'{s}' is not a search: must be linear or kdtree")),
        }
    }
}

/// One neighbour found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// Index into [`Library::entries`].
    pub index: usize,
    /// L1 distance.
    pub distance: f32,
}

/// Labelled signatures and the settings they were made with.
pub struct Library {
    /// Normal-estimation radius, metres.
    pub normal_radius_m: f64,
    entries: Vec<Entry>,
    size_weight: f32,
    tree: Option<ImmutableKdTree<f32, KEY_LEN>>,
}

/// Length of a search key: the 308 bins and the weighted height.
pub const KEY_LEN: usize = VFH_LEN + 1;

/// The default weight of the height in the distance: 400 per metre (10 cm count as much
/// as 40 % of one VFH block; chosen on the library's own seeds, `vfh_library confusion`).
pub const SIZE_WEIGHT: f32 = 400.0;

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Library")
            .field("normal_radius_m", &self.normal_radius_m)
            .field("entries", &self.entries.len())
            .finish()
    }
}

impl Library {
    /// A library of `entries` made with normals of `normal_radius_m`.
    pub fn new(normal_radius_m: f64, entries: Vec<Entry>) -> Result<Library, LibraryError> {
        if entries.is_empty() {
            return Err(LibraryError::Empty);
        }
        for (index, e) in entries.iter().enumerate() {
            let species = e.species.clone().unwrap_or_else(|| "-".into());
            for (field, value) in [
                ("species", &species),
                ("class", &e.class),
                ("source", &e.source),
                ("view", &e.view),
            ] {
                if value.is_empty() || value.contains(['\t', '\n', '\r']) {
                    return Err(LibraryError::BadField {
                        index,
                        field,
                        value: value.clone(),
                    });
                }
            }
            for (field, value) in [("species", &species), ("class", &e.class)] {
                if value.contains(' ') {
                    return Err(LibraryError::BadField {
                        index,
                        field,
                        value: value.clone(),
                    });
                }
            }
        }
        Ok(Library {
            normal_radius_m,
            entries,
            size_weight: SIZE_WEIGHT,
            tree: None,
        })
    }

    /// The entries.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Never true (a library has entries); for clippy's `len` convention.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The weight of the height difference in the distance (per metre).
    pub fn size_weight(&self) -> f32 {
        self.size_weight
    }

    /// Sets the weight of the height difference (drops a built tree).
    pub fn set_size_weight(&mut self, weight: f32) {
        if weight != self.size_weight {
            self.size_weight = weight;
            self.tree = None;
        }
    }

    fn key(&self, sig: &Vfh, top_m: f32) -> [f32; KEY_LEN] {
        let mut k = [0f32; KEY_LEN];
        k[..VFH_LEN].copy_from_slice(&sig.0);
        k[VFH_LEN] = self.size_weight * top_m;
        k
    }

    /// Builds the k-d tree [`Search::KdTree`] needs (once).
    pub fn build_tree(&mut self) -> Result<(), LibraryError> {
        if self.tree.is_none() {
            let points: Vec<[f32; KEY_LEN]> = self
                .entries
                .iter()
                .map(|e| self.key(&e.signature, e.top_m))
                .collect();
            let tree = ImmutableKdTree::new_from_slice(&points)
                .map_err(|e| LibraryError::Tree(format!("{e:?}")))?;
            self.tree = Some(tree);
        }
        Ok(())
    }

    /// The `k` nearest entries to a cluster of signature `query` and height `top_m`, nearest
    /// first (ties by index). [`Search::KdTree`] falls back to the linear scan when the
    /// tree was not built.
    pub fn nearest(&self, query: &Vfh, top_m: f32, k: usize, search: Search) -> Vec<Neighbour> {
        let k = k.clamp(1, self.entries.len());
        if let (Search::KdTree, Some(tree)) = (search, &self.tree) {
            let k = NonZero::new(k).unwrap_or(NonZero::<usize>::MIN);
            return tree
                .query(&self.key(query, top_m))
                .nearest_n::<Manhattan<f32>>(k)
                .execute()
                .into_iter()
                .map(|r| Neighbour {
                    index: r.item as usize,
                    distance: r.distance,
                })
                .collect();
        }
        let mut best: Vec<Neighbour> = Vec::with_capacity(k + 1);
        for (index, e) in self.entries.iter().enumerate() {
            let bound = if best.len() == k {
                best[k - 1].distance
            } else {
                f32::INFINITY
            };
            let size = self.size_weight * (top_m - e.top_m).abs();
            let Some(bins) = l1_bounded(&query.0, &e.signature.0, bound - size) else {
                continue;
            };
            let distance = bins + size;
            let at = best.partition_point(|n| n.distance <= distance);
            best.insert(at, Neighbour { index, distance });
            best.truncate(k);
        }
        best
    }

    /// The library as its file text (see the module docs).
    pub fn to_text(&self) -> String {
        let mut out = String::with_capacity(self.entries.len() * 1200 + 256);
        let _ = writeln!(
            out,
            "# VFH model library: labelled VFHSignature308 signatures"
        );
        let _ = writeln!(out, "format {FORMAT}");
        let _ = writeln!(out, "version {VERSION}");
        let _ = writeln!(out, "bins {VFH_LEN}");
        let _ = writeln!(out, "normal_radius_m {}", self.normal_radius_m);
        let _ = writeln!(out, "viewpoint camera");
        let _ = writeln!(out, "entries {}", self.entries.len());
        let _ = writeln!(out, "# entry\tspecies\tclass\ttop_m\tsource\tview\tbins");
        for e in &self.entries {
            let _ = write!(
                out,
                "entry\t{}\t{}\t{:.3}\t{}\t{}\t",
                e.species.as_deref().unwrap_or("-"),
                e.class,
                e.top_m,
                e.source,
                e.view
            );
            for (i, v) in e.signature.0.iter().enumerate() {
                if i > 0 {
                    out.push(' ');
                }
                write_bin(&mut out, *v);
            }
            out.push('\n');
        }
        out
    }

    /// Parses a library file's text.
    pub fn from_text(text: &str) -> Result<Library, LibraryError> {
        let mut format = None;
        let mut version = None;
        let mut bins = None;
        let mut radius = None;
        let mut viewpoint = None;
        let mut count = None;
        let mut entries = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line_no = n + 1;
            let err = |problem: String| LibraryError::Parse {
                line: line_no,
                problem,
            };
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            if let Some(rest) = line.strip_prefix("entry\t") {
                if format.is_none() || count.is_none() {
                    return Err(err("an entry before the header (format ... entries)".into()));
                }
                let cols: Vec<&str> = rest.split('\t').collect();
                if cols.len() != 6 {
                    return Err(err(format!(
                        "an entry has 6 tab-separated columns after `entry`, found {}",
                        cols.len()
                    )));
                }
                let mut sig = [0f32; VFH_LEN];
                let mut k = 0;
                let top_m: f32 = cols[2]
                    .parse()
                    .ok()
                    .filter(|v: &f32| v.is_finite())
                    .ok_or_else(|| err(format!("top_m `{}` is not a finite number", cols[2])))?;
                for word in cols[5].split(' ').filter(|w| !w.is_empty()) {
                    if k == VFH_LEN {
                        return Err(err(format!("more than {VFH_LEN} bins")));
                    }
                    let v: f32 = word
                        .parse()
                        .map_err(|_| err(format!("bin {k}: `{word}` is not a number")))?;
                    if !v.is_finite() {
                        return Err(err(format!("bin {k} is not finite")));
                    }
                    sig[k] = v;
                    k += 1;
                }
                if k != VFH_LEN {
                    return Err(err(format!("{k} bins, {VFH_LEN} needed")));
                }
                entries.push(Entry {
                    species: (cols[0] != "-").then(|| cols[0].to_string()),
                    class: cols[1].to_string(),
                    top_m,
                    source: cols[3].to_string(),
                    view: cols[4].to_string(),
                    signature: Vfh(sig),
                });
                continue;
            }
            let (key, value) = line
                .split_once(' ')
                .ok_or_else(|| err(format!("`{line}` is not `key value` or an entry")))?;
            let value = value.trim();
            match key {
                "format" => {
                    if value != FORMAT {
                        return Err(err(format!("format `{value}`, expected `{FORMAT}`")));
                    }
                    format = Some(());
                }
                "version" => {
                    let v: u32 = value
                        .parse()
                        .map_err(|_| err(format!("version `{value}` is not a number")))?;
                    if v == 0 || v > VERSION {
                        return Err(err(format!(
                            "version {v}: this build reads versions 1 to {VERSION}"
                        )));
                    }
                    version = Some(v);
                }
                "bins" => {
                    let b: usize = value
                        .parse()
                        .map_err(|_| err(format!("bins `{value}` is not a number")))?;
                    if b != VFH_LEN {
                        return Err(err(format!(
                            "bins {b}: only {VFH_LEN} (VFHSignature308) is read"
                        )));
                    }
                    bins = Some(b);
                }
                "normal_radius_m" => {
                    let r: f64 = value
                        .parse()
                        .map_err(|_| err(format!("normal_radius_m `{value}` is not a number")))?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(err(format!("normal_radius_m must be > 0, got {value}")));
                    }
                    radius = Some(r);
                }
                "viewpoint" => {
                    if value != "camera" {
                        return Err(err(format!(
                            "viewpoint `{value}`: only `camera` is defined"
                        )));
                    }
                    viewpoint = Some(());
                }
                "entries" => {
                    count = Some(
                        value
                            .parse::<usize>()
                            .map_err(|_| err(format!("entries `{value}` is not a number")))?,
                    );
                }
                _ => return Err(err(format!("unknown record `{key}`"))),
            }
        }
        format.ok_or(LibraryError::MissingHeader("format"))?;
        version.ok_or(LibraryError::MissingHeader("version"))?;
        bins.ok_or(LibraryError::MissingHeader("bins"))?;
        viewpoint.ok_or(LibraryError::MissingHeader("viewpoint"))?;
        let radius = radius.ok_or(LibraryError::MissingHeader("normal_radius_m"))?;
        let count = count.ok_or(LibraryError::MissingHeader("entries"))?;
        if count != entries.len() {
            return Err(LibraryError::Parse {
                line: text.lines().count(),
                problem: format!(
                    "the header says {count} entries, the file has {}",
                    entries.len()
                ),
            });
        }
        Library::new(radius, entries)
    }
}

/// A bin as short text: integers bare, others to 4 decimals without trailing zeros
/// (bins are percentages; 1e-4 is far below one point's share of any cluster).
fn write_bin(out: &mut String, v: f32) {
    if v == 0.0 {
        out.push('0');
        return;
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    out.push_str(s);
}

/// L1 distance, or `None` once it exceeds `bound` (checked every 28 bins).
fn l1_bounded(a: &[f32; VFH_LEN], b: &[f32; VFH_LEN], bound: f32) -> Option<f32> {
    let mut sum = 0f32;
    for (ca, cb) in a.chunks_exact(28).zip(b.chunks_exact(28)) {
        let mut s = 0f32;
        for i in 0..28 {
            s += (ca[i] - cb[i]).abs();
        }
        sum += s;
        if sum > bound {
            return None;
        }
    }
    Some(sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sig(seed: u64) -> Vfh {
        let mut s = seed.wrapping_mul(0x9e3779b97f4a7c15) | 1;
        let mut v = [0f32; VFH_LEN];
        for x in v.iter_mut() {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            *x = ((s >> 40) % 1000) as f32 / 100.0;
        }
        Vfh(v)
    }

    fn library(n: u64) -> Library {
        let entries = (0..n)
            .map(|i| Entry {
                species: (i % 3 != 0).then(|| if i % 2 == 0 { "cattle" } else { "sheep" }.into()),
                class: if i % 3 == 0 {
                    "wall".into()
                } else {
                    ANIMAL.into()
                },
                source: format!("test {i}"),
                view: "side".into(),
                top_m: (i % 7) as f32 * 0.2,
                signature: sig(i),
            })
            .collect();
        Library::new(0.075, entries).expect("library")
    }

    #[test]
    fn text_round_trip() {
        let lib = library(20);
        let back = Library::from_text(&lib.to_text()).expect("parses");
        assert_eq!(back.len(), 20);
        assert_eq!(back.normal_radius_m, 0.075);
        for (a, b) in lib.entries().iter().zip(back.entries()) {
            assert_eq!(a.species, b.species);
            assert_eq!(a.class, b.class);
            assert_eq!(a.source, b.source);
            assert!(a.signature.l1_distance(&b.signature) < 1e-2);
        }
    }

    #[test]
    fn linear_and_tree_find_the_same_neighbours_as_brute_force() {
        let mut lib = library(300);
        lib.build_tree().expect("tree");
        for q in 1000..1020 {
            let query = sig(q);
            let top = (q % 5) as f32 * 0.3;
            let mut brute: Vec<(f32, usize)> = lib
                .entries()
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    let d = query.l1_distance(&e.signature) as f32
                        + SIZE_WEIGHT * (top - e.top_m).abs();
                    (d, i)
                })
                .collect();
            brute.sort_by(|a, b| a.0.total_cmp(&b.0));
            let lin = lib.nearest(&query, top, 5, Search::Linear);
            let tree = lib.nearest(&query, top, 5, Search::KdTree);
            for k in 0..5 {
                assert_eq!(lin[k].index, brute[k].1);
                assert!((lin[k].distance - brute[k].0).abs() < 1e-2);
                assert!((tree[k].distance - brute[k].0).abs() < 1e-2, "tree {k}");
            }
        }
    }

    #[test]
    fn bad_files_name_the_problem() {
        let good = library(2).to_text();
        let cases = [
            (
                good.replace("format livestock_perception/vfh_library", "format other"),
                "format",
            ),
            (good.replace("version 1", "version 9"), "version 9"),
            (good.replace("bins 308", "bins 33"), "bins 33"),
            (good.replace("entries 2", "entries 3"), "3 entries"),
            (good.replacen("\t0 ", "\tx ", 1), "not a number"),
            (
                good.replace("normal_radius_m 0.075\n", ""),
                "normal_radius_m",
            ),
        ];
        for (text, needle) in cases {
            let e = Library::from_text(&text).expect_err(needle).to_string();
            assert!(e.contains(needle), "`{e}` should mention `{needle}`");
        }
        assert!(matches!(
            Library::new(0.1, Vec::new()),
            Err(LibraryError::Empty)
        ));
    }
}
