//! The model library: labelled VFH signatures, its file format, and the nearest-neighbour
//! search the classifier asks it.
//!
//! # File format (`livestock_perception/vfh_library`, version 2)
//!
//! UTF-8 text, one record a line; `#` starts a comment line. The header, in this order:
//!
//! ```text
//! format livestock_perception/vfh_library
//! version 2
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
//! Then one line per signature, nine tab-separated columns after `entry`:
//!
//! ```text
//! entry <species> <class> <top_m> <bottom_m> <length_m> <width_m> <source> <view> <308 space-separated bins>
//! ```
//!
//! The four numbers are the cluster's scale, which VFH is blind to ([`Scale`]), metres
//! in the segmenter's ground frame (z up, ground z = 0): `top_m` its highest point
//! above the ground, `bottom_m` its lowest, `length_m` and `width_m` its extent along
//! and across its main horizontal axis (the principal axis of the points' horizontal
//! spread); `species` is `cattle`, `sheep` or `-` (not an animal); `class` is `animal` for the
//! animal to measure, anything else (`wall`, `gate`, `stall_bar`, `person`, `bale`,
//! `feed_bin`, `occluded_animal`, `floor`, ...) for a cluster to reject; `source` and
//! `view` are free text without tabs (where the cluster came from, and how it was seen).
//! Bins are decimal numbers.
//!
//! Version 1 (still read) has six columns after `entry`: species, class, `top_m`,
//! source, view, bins; its entries have no `bottom_m`, `length_m` or `width_m` (NaN),
//! so a version 1 library is searched on the VFH and the height alone.
//!
//! A reader rejects another format name, a newer version, a
//! wrong bin count, a count of entries that does not match, and non-finite bins, naming
//! the line.
//!
//! # Search
//!
//! L1 (Manhattan) distance between signatures, plus each scale difference times its
//! weight ([`ScaleWeights`]: VFH is blind to scale; the height tells a lamb from a cow
//! and a wall from either, the length and width a calf from a ram, the lowest point an
//! animal standing on the ground from one whose legs are hidden), the k nearest
//! ([`Library::nearest`]). A scale column some entry lacks (NaN: a version 1 library)
//! is left out of every distance. Two exact searches give the same neighbours: a
//! linear scan ([`Search::Linear`]) and a kiddo k-d tree over the 312 dimensions
//! ([`Search::KdTree`]). `vfh_library bench`
//! times both on a library; see the README for which is faster at the shipped size.

use super::vfh::{Vfh, VFH_LEN};
use kiddo::{ImmutableKdTree, Manhattan};
use std::fmt::Write as _;
use std::num::NonZero;
use thiserror::Error;

/// The format name on the first record line.
pub const FORMAT: &str = "livestock_perception/vfh_library";
/// The version written (and the newest read).
pub const VERSION: u32 = 2;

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
    /// The cluster's scale (NaN fields: not recorded, a version 1 file).
    pub scale: Scale,
    /// The signature.
    pub signature: Vfh,
}

/// A cluster's scale and placement, which VFH ignores, metres in the segmenter's ground
/// frame (z up, ground z = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale {
    /// Highest point above the ground.
    pub top_m: f32,
    /// Lowest point above the ground.
    pub bottom_m: f32,
    /// Extent along the main horizontal axis.
    pub length_m: f32,
    /// Extent across it, horizontally.
    pub width_m: f32,
}

impl Scale {
    /// A scale with only the height known (what a version 1 entry records).
    pub fn height_only(top_m: f32) -> Scale {
        Scale {
            top_m,
            bottom_m: f32::NAN,
            length_m: f32::NAN,
            width_m: f32::NAN,
        }
    }

    /// The four values in the file's column order.
    pub fn values(&self) -> [f32; SCALE_LEN] {
        [self.top_m, self.bottom_m, self.length_m, self.width_m]
    }
}

/// Number of scale columns.
pub const SCALE_LEN: usize = 4;

/// Weights of the scale differences in the distance, per metre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleWeights {
    /// Of the height (`top_m`).
    pub top: f32,
    /// Of the lowest point (`bottom_m`).
    pub bottom: f32,
    /// Of the length.
    pub length: f32,
    /// Of the width.
    pub width: f32,
}

impl ScaleWeights {
    /// The weights in the file's column order.
    pub fn values(&self) -> [f32; SCALE_LEN] {
        [self.top, self.bottom, self.length, self.width]
    }
}

impl Default for ScaleWeights {
    fn default() -> Self {
        ScaleWeights {
            top: SIZE_WEIGHT,
            bottom: BOTTOM_WEIGHT,
            length: LENGTH_WEIGHT,
            width: WIDTH_WEIGHT,
        }
    }
}

impl Entry {
    /// The cluster's highest point above the ground, metres.
    pub fn top_m(&self) -> f32 {
        self.scale.top_m
    }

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
    version: u32,
    weights: ScaleWeights,
    /// Per scale column: every entry has it (otherwise it is left out of distances).
    present: [bool; SCALE_LEN],
    tree: Option<ImmutableKdTree<f32, KEY_LEN>>,
}

/// Length of a search key: the 308 bins and the four weighted scale values.
pub const KEY_LEN: usize = VFH_LEN + SCALE_LEN;

/// The default weight of the height in the distance: 400 per metre (10 cm count as much
/// as 40 % of one VFH block; chosen on the library's own seeds, `vfh_library confusion`).
pub const SIZE_WEIGHT: f32 = 400.0;
/// The default weight of the lowest point's difference, per metre.
pub const BOTTOM_WEIGHT: f32 = 0.0;
/// The default weight of the length's difference, per metre.
pub const LENGTH_WEIGHT: f32 = 0.0;
/// The default weight of the width's difference, per metre.
pub const WIDTH_WEIGHT: f32 = 0.0;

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
        let mut present = [true; SCALE_LEN];
        for (index, e) in entries.iter().enumerate() {
            let v = e.scale.values();
            if !v[0].is_finite() {
                return Err(LibraryError::BadField {
                    index,
                    field: "top_m",
                    value: v[0].to_string(),
                });
            }
            for (p, x) in present.iter_mut().zip(v) {
                *p &= x.is_finite();
            }
        }
        Ok(Library {
            normal_radius_m,
            entries,
            version: VERSION,
            weights: ScaleWeights::default(),
            present,
            tree: None,
        })
    }

    /// The format version the library was read from ([`VERSION`] when made in memory;
    /// it is always written as [`VERSION`]).
    pub fn version(&self) -> u32 {
        self.version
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

    /// The weights of the scale differences in the distance (per metre).
    pub fn weights(&self) -> ScaleWeights {
        self.weights
    }

    /// Sets the weights of the scale differences (drops a built tree).
    pub fn set_weights(&mut self, weights: ScaleWeights) {
        if weights != self.weights {
            self.weights = weights;
            self.tree = None;
        }
    }

    /// Which scale columns (top, bottom, length, width) every entry has: the ones the
    /// distance uses.
    pub fn scale_present(&self) -> [bool; SCALE_LEN] {
        self.present
    }

    /// The effective weights: a column some entry lacks weighs 0.
    fn effective_weights(&self) -> [f32; SCALE_LEN] {
        let mut w = self.weights.values();
        for (w, p) in w.iter_mut().zip(self.present) {
            if !p {
                *w = 0.0;
            }
        }
        w
    }

    /// The weighted scale part of the distance between a cluster and an entry.
    fn scale_distance(&self, w: &[f32; SCALE_LEN], a: &Scale, b: &Scale) -> f32 {
        let (a, b) = (a.values(), b.values());
        let mut d = 0f32;
        for i in 0..SCALE_LEN {
            if w[i] != 0.0 {
                d += w[i] * (a[i] - b[i]).abs();
            }
        }
        d
    }

    fn key(&self, sig: &Vfh, scale: &Scale) -> [f32; KEY_LEN] {
        let w = self.effective_weights();
        let mut k = [0f32; KEY_LEN];
        k[..VFH_LEN].copy_from_slice(&sig.0);
        for (i, v) in scale.values().into_iter().enumerate() {
            k[VFH_LEN + i] = if w[i] != 0.0 { w[i] * v } else { 0.0 };
        }
        k
    }

    /// Builds the k-d tree [`Search::KdTree`] needs (once).
    pub fn build_tree(&mut self) -> Result<(), LibraryError> {
        if self.tree.is_none() {
            let points: Vec<[f32; KEY_LEN]> = self
                .entries
                .iter()
                .map(|e| self.key(&e.signature, &e.scale))
                .collect();
            let tree = ImmutableKdTree::new_from_slice(&points)
                .map_err(|e| LibraryError::Tree(format!("{e:?}")))?;
            self.tree = Some(tree);
        }
        Ok(())
    }

    /// The `k` nearest entries to a cluster of signature `query` and scale `scale`,
    /// nearest first (ties by index). [`Search::KdTree`] falls back to the linear scan
    /// when the tree was not built. A scale value of the query that is not finite makes
    /// its column weigh nothing for this query.
    pub fn nearest(&self, query: &Vfh, scale: &Scale, k: usize, search: Search) -> Vec<Neighbour> {
        let mut w = self.effective_weights();
        let q = scale.values();
        let complete = q.iter().zip(&w).all(|(v, w)| *w == 0.0 || v.is_finite());
        for (w, v) in w.iter_mut().zip(q) {
            if !v.is_finite() {
                *w = 0.0;
            }
        }
        let k = k.clamp(1, self.entries.len());
        if let (Search::KdTree, Some(tree), true) = (search, &self.tree, complete) {
            let k = NonZero::new(k).unwrap_or(NonZero::<usize>::MIN);
            return tree
                .query(&self.key(query, scale))
                .nearest_n::<Manhattan<f32>>(k)
                .execute()
                .into_iter()
                .map(|r| Neighbour {
                    index: r.item as usize,
                    distance: r.distance,
                })
                .collect();
        }
        self.scan(query, scale, k, &w, |_| true)
    }

    /// The `k` nearest animal entries ([`Entry::is_animal`]) to a cluster, by the L1
    /// distance of the signatures plus the scale differences weighted by `weights`
    /// (columns some entry lacks, or the query does not have, weigh nothing): the
    /// neighbours the species is voted among. Linear scan, nearest first.
    pub fn nearest_animals(
        &self,
        query: &Vfh,
        scale: &Scale,
        k: usize,
        weights: &ScaleWeights,
    ) -> Vec<Neighbour> {
        let mut w = weights.values();
        for ((w, p), v) in w.iter_mut().zip(self.present).zip(scale.values()) {
            if !p || !v.is_finite() {
                *w = 0.0;
            }
        }
        self.scan(query, scale, k.max(1), &w, Entry::is_animal)
    }

    /// The exact k nearest among the entries `keep` admits.
    fn scan(
        &self,
        query: &Vfh,
        scale: &Scale,
        k: usize,
        w: &[f32; SCALE_LEN],
        keep: impl Fn(&Entry) -> bool,
    ) -> Vec<Neighbour> {
        let mut best: Vec<Neighbour> = Vec::with_capacity(k + 1);
        for (index, e) in self.entries.iter().enumerate() {
            if !keep(e) {
                continue;
            }
            let bound = if best.len() == k {
                best[k - 1].distance
            } else {
                f32::INFINITY
            };
            let size = self.scale_distance(w, scale, &e.scale);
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
        let _ = writeln!(
            out,
            "# entry\tspecies\tclass\ttop_m\tbottom_m\tlength_m\twidth_m\tsource\tview\tbins"
        );
        for e in &self.entries {
            let _ = write!(
                out,
                "entry\t{}\t{}\t",
                e.species.as_deref().unwrap_or("-"),
                e.class,
            );
            for v in e.scale.values() {
                if v.is_finite() {
                    let _ = write!(out, "{v:.3}\t");
                } else {
                    out.push_str("nan\t");
                }
            }
            let _ = write!(out, "{}\t{}\t", e.source, e.view);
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
                let (Some(()), Some(_), Some(v)) = (format, count, version) else {
                    return Err(err(
                        "an entry before the header (format, version ... entries)".into(),
                    ));
                };
                let cols: Vec<&str> = rest.split('\t').collect();
                let want = if v == 1 { 6 } else { 9 };
                if cols.len() != want {
                    return Err(err(format!(
                        "a version {v} entry has {want} tab-separated columns after `entry`, found {}",
                        cols.len()
                    )));
                }
                let number = |i: usize, name: &str, nan_ok: bool| -> Result<f32, LibraryError> {
                    let x = cols[i];
                    if nan_ok && x == "nan" {
                        return Ok(f32::NAN);
                    }
                    x.parse()
                        .ok()
                        .filter(|v: &f32| v.is_finite())
                        .ok_or_else(|| err(format!("{name} `{x}` is not a finite number")))
                };
                let scale = if v == 1 {
                    Scale::height_only(number(2, "top_m", false)?)
                } else {
                    Scale {
                        top_m: number(2, "top_m", false)?,
                        bottom_m: number(3, "bottom_m", true)?,
                        length_m: number(4, "length_m", true)?,
                        width_m: number(5, "width_m", true)?,
                    }
                };
                let (source, view, bins) = if v == 1 {
                    (cols[3], cols[4], cols[5])
                } else {
                    (cols[6], cols[7], cols[8])
                };
                let mut sig = [0f32; VFH_LEN];
                let mut k = 0;
                for word in bins.split(' ').filter(|w| !w.is_empty()) {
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
                    scale,
                    source: source.to_string(),
                    view: view.to_string(),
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
        let version = version.ok_or(LibraryError::MissingHeader("version"))?;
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
        let mut lib = Library::new(radius, entries)?;
        lib.version = version;
        Ok(lib)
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

    fn scale_of(i: u64) -> Scale {
        Scale {
            top_m: (i % 7) as f32 * 0.2,
            bottom_m: (i % 3) as f32 * 0.1,
            length_m: 0.5 + (i % 11) as f32 * 0.15,
            width_m: 0.2 + (i % 5) as f32 * 0.1,
        }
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
                scale: scale_of(i),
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
            for (x, y) in a.scale.values().iter().zip(b.scale.values()) {
                assert!((x - y).abs() < 1e-3, "{x} {y}");
            }
            assert!(a.signature.l1_distance(&b.signature) < 1e-2);
        }
        assert_eq!(back.scale_present(), [true; SCALE_LEN]);
    }

    /// A version 1 file (six columns, the height alone) still reads, and is searched on
    /// the VFH and the height only.
    #[test]
    fn version_1_files_read_with_the_height_alone() {
        let lib = library(30);
        let mut v1 = String::new();
        for line in lib.to_text().lines() {
            if line == "version 2" {
                v1.push_str("version 1\n");
            } else if let Some(rest) = line.strip_prefix("entry\t") {
                let c: Vec<&str> = rest.split('\t').collect();
                v1.push_str(&format!(
                    "entry\t{}\t{}\t{}\t{}\t{}\t{}\n",
                    c[0], c[1], c[2], c[6], c[7], c[8]
                ));
            } else {
                v1.push_str(line);
                v1.push('\n');
            }
        }
        let back = Library::from_text(&v1).expect("a version 1 file parses");
        assert_eq!(back.len(), 30);
        assert_eq!(back.version(), 1);
        assert_eq!(back.scale_present(), [true, false, false, false]);
        assert!(back.entries()[4].scale.length_m.is_nan());
        assert!((back.entries()[4].top_m() - lib.entries()[4].top_m()).abs() < 1e-3);
        let query = sig(5000);
        let scale = scale_of(3);
        let near = back.nearest(&query, &scale, 3, Search::Linear);
        let mut brute: Vec<(f32, usize)> = back
            .entries()
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let d = query.l1_distance(&e.signature) as f32
                    + SIZE_WEIGHT * (scale.top_m - e.top_m()).abs();
                (d, i)
            })
            .collect();
        brute.sort_by(|a, b| a.0.total_cmp(&b.0));
        for k in 0..3 {
            assert_eq!(near[k].index, brute[k].1);
            assert!((near[k].distance - brute[k].0).abs() < 1e-2);
        }
        // a version 1 entry with version 2's columns is an error naming the count
        let bad = v1.replace("version 1", "version 2");
        let e = Library::from_text(&bad)
            .expect_err("column count")
            .to_string();
        assert!(e.contains("9 tab-separated columns"), "{e}");
    }

    #[test]
    fn linear_and_tree_find_the_same_neighbours_as_brute_force() {
        let mut lib = library(300);
        lib.build_tree().expect("tree");
        for q in 1000..1020 {
            let query = sig(q);
            let scale = scale_of(q * 7 + 1);
            let w = ScaleWeights::default();
            let mut brute: Vec<(f32, usize)> = lib
                .entries()
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    let d = query.l1_distance(&e.signature) as f32
                        + w.top * (scale.top_m - e.scale.top_m).abs()
                        + w.bottom * (scale.bottom_m - e.scale.bottom_m).abs()
                        + w.length * (scale.length_m - e.scale.length_m).abs()
                        + w.width * (scale.width_m - e.scale.width_m).abs();
                    (d, i)
                })
                .collect();
            brute.sort_by(|a, b| a.0.total_cmp(&b.0));
            let lin = lib.nearest(&query, &scale, 5, Search::Linear);
            let tree = lib.nearest(&query, &scale, 5, Search::KdTree);
            for k in 0..5 {
                assert_eq!(lin[k].index, brute[k].1);
                assert!((lin[k].distance - brute[k].0).abs() < 1e-2);
                assert!((tree[k].distance - brute[k].0).abs() < 1e-2, "tree {k}");
            }
        }
    }

    #[test]
    fn nearest_animals_are_the_nearest_animal_entries_by_their_weights() {
        let lib = library(200);
        let w = ScaleWeights {
            top: 400.0,
            bottom: 0.0,
            length: 0.0,
            width: 500.0,
        };
        for q in 0..10 {
            let query = sig(3000 + q);
            let scale = scale_of(q * 5 + 2);
            let mut brute: Vec<(f32, usize)> = lib
                .entries()
                .iter()
                .enumerate()
                .filter(|(_, e)| e.is_animal())
                .map(|(i, e)| {
                    let d = query.l1_distance(&e.signature) as f32
                        + w.top * (scale.top_m - e.scale.top_m).abs()
                        + w.width * (scale.width_m - e.scale.width_m).abs();
                    (d, i)
                })
                .collect();
            brute.sort_by(|a, b| a.0.total_cmp(&b.0));
            let near = lib.nearest_animals(&query, &scale, 4, &w);
            assert_eq!(near.len(), 4);
            for k in 0..4 {
                assert_eq!(near[k].index, brute[k].1);
                assert!((near[k].distance - brute[k].0).abs() < 1e-2);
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
            (good.replace("version 2", "version 9"), "version 9"),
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
