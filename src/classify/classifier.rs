//! Picking the animal among the segmenter's clusters: each cluster's VFH (normals
//! estimated as the library's were) and height are matched against the library; a
//! cluster with at least `min_votes` animal entries among its `k` nearest within
//! `max_distance` is a candidate, and the candidate with the most such votes (plus
//! `standing_bonus` when it reaches down to the ground: the animal stands on it, while a
//! second animal behind it has its legs hidden) is the animal, of the species most
//! common among those votes. Everything else is rejected, and a cluster that fails the
//! cheap shape test ([`Classifier::plausible`]) without a signature.
//!
//! An animal model ([`super::boost`] trees over [`model_feature_names`], shipped as
//! [`DEFAULT_MODEL`]) then has the last word: its likeliest cluster, at least
//! `model_min` likely, replaces the votes' choice when that one is less than
//! `model_ratio` as likely (or there is none), and the votes' choice is dropped when the
//! model gives it under `model_reject` (off by default). Last, a cluster in front of the
//! choice, partly hiding it, that both the library (an animal vote) and the model (at
//! least `front_ratio` of the choice's probability) take for an animal is the animal:
//! the one behind it is a second animal.

use super::boost::{BoostError, Model};
use super::library::{Library, LibraryError, Neighbour, Scale, ScaleWeights, Search};
use super::vfh::{vfh, Vfh, VfhError, VfhParams};
use crate::cloud::Cloud;
use crate::normals::{
    estimate_normals, fit_plane, flip_towards_viewpoint, NormalError, NormalParams,
};
use crate::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
use crate::spatial::PointTree;
use std::path::Path;
use thiserror::Error;

/// The library shipped in the repository (`models/vfh_library.txt`), compiled in: what
/// `library_file: ""` means. Rebuilt by `vfh_library build --sim` (see the README).
pub const DEFAULT_LIBRARY: &str = include_str!("../../models/vfh_library.txt");

/// The animal model shipped in the repository (`models/vfh_model.txt`, boosted trees over
/// [`model_feature_names`], trained on the clusters of the shipped library's scenes and
/// of 500 more of the same seed), compiled in: what `model_file: ""` means. Rebuilt with
/// the library (`vfh_library build --sim --model FILE --model-scenes 600`).
pub const DEFAULT_MODEL: &str = include_str!("../../models/vfh_model.txt");

/// Classifier parameters.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `library_file` | `""` (the shipped library) | the model library |
/// | `max_distance` | 250 | largest distance (L1 of the VFHs plus the weighted height difference) to an animal entry that still accepts; a VFH's mass is about 400 |
/// | `k` | 9 | neighbours that vote: the animal entries among them rank the candidates and give the confidence |
/// | `min_votes` | 3 | animal entries among the `k` (within `max_distance`) that make a cluster a candidate |
/// | `standing_m` | 0.15 | a cluster whose lowest point is below this height (m) stands on the ground |
/// | `standing_bonus` | 3 | votes added to a standing candidate's when the candidates are ranked |
/// | `solid_fill` | 0.9 | a standing cluster whose silhouette is at least this wide low down (0.1-0.35 of its top) as at its trunk (0.55-0.85: [`Silhouette::low_fill`]) has a full side down to the ground, no legs under a trunk, and gets no standing bonus (a bale, a bin; standing animals measure 0.1-0.4, bales and bins mostly over 0.9); 0: off |
/// | `behind_m` | 0.3 | a candidate whose bearings overlap a nearer, not solid candidate's and whose nearest point is more than this much farther away is behind it (a second animal) and gets no standing bonus; 0: off |
/// | `min_points` | 30 | a smaller cluster is rejected without a signature |
/// | `max_top_m` | 2.5 | a cluster reaching higher is rejected without a signature (walls) |
/// | `max_length_m` | 4.0 | a cluster whose horizontal extent (bounding-box diagonal) is longer is rejected without a signature |
/// | `min_top_m` | 0.25 | a cluster whose top is lower is rejected without a signature (floor remnants) |
/// | `min_length_m` | 0.3 | a cluster shorter than this along its main horizontal axis is rejected without a signature (a piece split off an animal; an animal seen end-on is at least its width, 0.38 m) |
/// | `upright_ratio` | 2.0 | a cluster whose top is higher than this many times its length and ... |
/// | `upright_width_ratio` | 0.45 | ... whose width is under this share of its length is upright and thin, a person, and is rejected without a signature (an animal seen end-on is about as wide as it is long) |
/// | `species_width_weight` | 500 | per metre of width difference in the distance to the animal entries the species is voted among (libraries of version 2) |
/// | `min_thickness` | 0.04 | a cluster flatter than this (smallest to largest principal standard deviation; an animal's is at least 0.07) is rejected without a signature (walls, boards) |
/// | `sample_points` | 300 | a larger cluster is ranked on the VFH of an even sample of this many points (their normals from the whole cluster); the accepted one then gets its exact, PCL-equal signature for species and confidence; 0: all exact |
/// | `size_weight` | 400 | per metre of height difference, added to the L1 distance |
/// | `bottom_weight` | see [`ScaleWeights::default`] | per metre of difference in the lowest point, added to the distance (libraries of version 2) |
/// | `length_weight` | see [`ScaleWeights::default`] | per metre of difference in the length along the main horizontal axis (version 2) |
/// | `width_weight` | see [`ScaleWeights::default`] | per metre of difference in the width across it (version 2) |
/// | `viewpoint` | `[0, 0, 1.2]` | the camera in the clusters' frame (the segmenter's ground frame: `[0, 0, camera height]`) |
/// | `search` | linear | exact search: `linear` or `kdtree` |
/// | `model_file` | `""` (the shipped model) | the animal model ([`super::boost`] trees over [`model_feature_names`]); `none`: the neighbours' votes alone decide |
/// | `model_min` | 0.3 | the model's likeliest cluster, at least this likely an animal, ... |
/// | `model_ratio` | 0.5 | ... is accepted instead of the neighbours' choice when that one is less than this share as likely (or there is none) |
/// | `model_reject` | 0 (off) | the neighbours' choice is rejected when the model gives it less than this (and no cluster reaches `model_min`) |
/// | `front_ratio` | 0.8 | the choice gives way to a cluster in front of it (bearings overlapping, its nearest point more than `behind_m` nearer) with an animal entry among its `k` neighbours that the model gives at least `model_min` and at least this share of the choice's probability: the animal in front is the one to measure, the one it partly hides a second animal; 0 (or `behind_m` 0): off |
#[derive(Clone, Debug, PartialEq)]
pub struct ClassifierParams {
    /// Path of a library file; empty: [`DEFAULT_LIBRARY`].
    pub library_file: String,
    /// L1 acceptance threshold.
    pub max_distance: f64,
    /// Neighbours for the confidence.
    pub k: usize,
    /// Animal votes among the `k` that make a candidate.
    pub min_votes: usize,
    /// Lowest point below which a cluster stands on the ground, metres.
    pub standing_m: f64,
    /// Votes added to a standing candidate's for the ranking.
    pub standing_bonus: usize,
    /// Low fill from which a standing cluster is solid (no bonus); 0: off.
    pub solid_fill: f64,
    /// How much farther a candidate overlapping a nearer one must be to be behind it
    /// (no bonus), metres; 0: off.
    pub behind_m: f64,
    /// Smallest cluster considered.
    pub min_points: usize,
    /// Highest cluster top considered, metres.
    pub max_top_m: f64,
    /// Longest horizontal extent considered, metres.
    pub max_length_m: f64,
    /// Lowest cluster top considered, metres.
    pub min_top_m: f64,
    /// Smallest thickness (smallest to largest principal standard deviation) considered.
    pub min_thickness: f64,
    /// Shortest length along the main horizontal axis considered, metres.
    pub min_length_m: f64,
    /// Top over length above which a thin cluster is upright (a person).
    pub upright_ratio: f64,
    /// Width over length below which an upright cluster is thin.
    pub upright_width_ratio: f64,
    /// Weight of the width difference in the species vote, per metre.
    pub species_width_weight: f64,
    /// Larger clusters are ranked on the VFH of a sample of this many points (0: never).
    pub sample_points: usize,
    /// Weight of the height difference in the distance, per metre.
    pub size_weight: f64,
    /// Weight of the difference in the lowest point, per metre.
    pub bottom_weight: f64,
    /// Weight of the length difference, per metre.
    pub length_weight: f64,
    /// Weight of the width difference, per metre.
    pub width_weight: f64,
    /// Camera position in the clusters' frame, metres.
    pub viewpoint: [f64; 3],
    /// Which exact search.
    pub search: Search,
    /// Path of the animal model; empty: [`DEFAULT_MODEL`]; `none`: no model.
    pub model_file: String,
    /// Probability from which the model's likeliest cluster may be accepted.
    pub model_min: f64,
    /// Share of that probability under which the neighbours' choice gives way to it.
    pub model_ratio: f64,
    /// Probability under which the neighbours' choice is rejected.
    pub model_reject: f64,
    /// Share of the choice's probability from which a likely animal in front of it
    /// takes its place; 0: off.
    pub front_ratio: f64,
}

impl Default for ClassifierParams {
    fn default() -> Self {
        ClassifierParams {
            library_file: String::new(),
            max_distance: 250.0,
            k: 9,
            min_votes: 3,
            standing_m: 0.15,
            standing_bonus: 3,
            solid_fill: 0.9,
            behind_m: 0.3,
            min_points: 30,
            max_top_m: 2.5,
            max_length_m: 4.0,
            min_top_m: 0.25,
            min_thickness: 0.04,
            min_length_m: 0.3,
            upright_ratio: 2.0,
            upright_width_ratio: 0.45,
            species_width_weight: 500.0,
            sample_points: 300,
            size_weight: f64::from(super::library::SIZE_WEIGHT),
            bottom_weight: f64::from(super::library::BOTTOM_WEIGHT),
            length_weight: f64::from(super::library::LENGTH_WEIGHT),
            width_weight: f64::from(super::library::WIDTH_WEIGHT),
            viewpoint: [0.0, 0.0, 1.2],
            search: Search::Linear,
            model_file: String::new(),
            model_min: 0.3,
            model_ratio: 0.5,
            model_reject: 0.0,
            front_ratio: 0.8,
        }
    }
}

fn invalid(name: &str, reason: &str, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

impl ClassifierParams {
    /// The weights of the scale differences in the distance.
    pub fn scale_weights(&self) -> ScaleWeights {
        ScaleWeights {
            top: self.size_weight as f32,
            bottom: self.bottom_weight as f32,
            length: self.length_weight as f32,
            width: self.width_weight as f32,
        }
    }

    /// From the node's parameters, each checked.
    pub fn from_params(p: &Params) -> Result<ClassifierParams, ParamError> {
        let max_distance = p.f64("max_distance")?;
        if !(max_distance.is_finite() && max_distance > 0.0) {
            return Err(invalid("max_distance", "must be > 0", max_distance));
        }
        let k = p.usize("k")?;
        if k == 0 {
            return Err(invalid("k", "must be >= 1", 0));
        }
        let v = p.f64s("viewpoint")?;
        let viewpoint: [f64; 3] = match v {
            [x, y, z] if [x, y, z].iter().all(|c| c.is_finite()) => [*x, *y, *z],
            _ => {
                return Err(invalid(
                    "viewpoint",
                    "must be [x, y, z], finite",
                    format!("{v:?}"),
                ))
            }
        };
        let search = p
            .string("search")?
            .parse::<Search>()
            .map_err(|e| invalid("search", &e, p.string("search").unwrap_or_default()))?;
        let positive = |name: &str| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(invalid(name, "must be > 0", v))
            }
        };
        let weight = |name: &str| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(invalid(name, "must be >= 0", v))
            }
        };
        let size_weight = weight("size_weight")?;
        let min_votes = p.usize("min_votes")?;
        if min_votes == 0 || min_votes > k {
            return Err(invalid("min_votes", "must be in 1..=k", min_votes));
        }
        Ok(ClassifierParams {
            library_file: p.string("library_file")?.to_string(),
            max_distance,
            k,
            min_votes,
            standing_m: p.f64("standing_m")?,
            standing_bonus: p.usize("standing_bonus")?,
            solid_fill: weight("solid_fill")?,
            behind_m: weight("behind_m")?,
            min_points: p.usize("min_points")?.max(2),
            max_top_m: positive("max_top_m")?,
            max_length_m: positive("max_length_m")?,
            min_top_m: p.f64("min_top_m")?,
            min_thickness: p.f64("min_thickness")?,
            min_length_m: p.f64("min_length_m")?,
            upright_ratio: positive("upright_ratio")?,
            upright_width_ratio: p.f64("upright_width_ratio")?,
            species_width_weight: weight("species_width_weight")?,
            sample_points: p.usize("sample_points")?,
            size_weight,
            bottom_weight: weight("bottom_weight")?,
            length_weight: weight("length_weight")?,
            width_weight: weight("width_weight")?,
            viewpoint,
            search,
            model_file: p.string("model_file")?.to_string(),
            model_min: weight("model_min")?,
            model_ratio: weight("model_ratio")?,
            model_reject: weight("model_reject")?,
            front_ratio: weight("front_ratio")?,
        })
    }
}

/// The classifier's parameters as the node declares them.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = ClassifierParams::default();
    let specs = vec![
        ParamSpec::new("library_file", ParamValue::String(d.library_file.clone()), "VFH model library file (vfh_library build); empty: the library shipped with the package"),
        ParamSpec::new("max_distance", ParamValue::Double(d.max_distance), "largest L1 distance between a cluster's VFH and an animal entry that accepts it (a VFH's mass is about 400)"),
        ParamSpec::new("k", ParamValue::Integer(d.k as i64), "nearest library entries that vote for the confidence"),
        ParamSpec::new("min_votes", ParamValue::Integer(d.min_votes as i64), "animal entries among the k nearest (within max_distance) that make a cluster a candidate (1..=k)"),
        ParamSpec::new("standing_m", ParamValue::Double(d.standing_m), "a cluster whose lowest point is below this height (m) stands on the ground"),
        ParamSpec::new("standing_bonus", ParamValue::Integer(d.standing_bonus as i64), "votes added to a standing candidate's when the candidates are ranked (a second animal behind the first has its legs hidden)"),
        ParamSpec::new("solid_fill", ParamValue::Double(d.solid_fill), "a standing cluster whose silhouette is at least this wide low down (0.1-0.35 of its top) as at its trunk (0.55-0.85) has a full side down to the ground (a bale, a bin) and gets no standing bonus; 0: off"),
        ParamSpec::new("behind_m", ParamValue::Double(d.behind_m), "a candidate whose bearings overlap a nearer, not solid candidate's and whose nearest point is more than this (m) farther is behind it (a second animal) and gets no standing bonus; 0: off"),
        ParamSpec::new("min_points", ParamValue::Integer(d.min_points as i64), "clusters with fewer points are rejected without a signature"),
        ParamSpec::new("max_top_m", ParamValue::Double(d.max_top_m), "clusters reaching higher above the ground (m) are rejected without a signature"),
        ParamSpec::new("max_length_m", ParamValue::Double(d.max_length_m), "clusters longer than this horizontally (m) are rejected without a signature"),
        ParamSpec::new("min_top_m", ParamValue::Double(d.min_top_m), "clusters whose top is lower above the ground (m) are rejected without a signature (floor remnants, litter)"),
        ParamSpec::new("min_thickness", ParamValue::Double(d.min_thickness), "clusters flatter than this (smallest to largest principal standard deviation) are rejected without a signature (walls, boards, floor)"),
        ParamSpec::new("min_length_m", ParamValue::Double(d.min_length_m), "clusters shorter than this along their main horizontal axis (m) are rejected without a signature (pieces split off an animal)"),
        ParamSpec::new("upright_ratio", ParamValue::Double(d.upright_ratio), "a cluster whose top is more than this many times its length, and whose width is under upright_width_ratio of its length, is upright and thin (a person) and rejected without a signature"),
        ParamSpec::new("upright_width_ratio", ParamValue::Double(d.upright_width_ratio), "width over length under which an upright cluster (see upright_ratio) is thin; 0: the upright test is off"),
        ParamSpec::new("species_width_weight", ParamValue::Double(d.species_width_weight), "weight of the difference in cluster width (per metre) in the distance to the animal entries the species is voted among (libraries of version 2)"),
        ParamSpec::new("sample_points", ParamValue::Integer(d.sample_points as i64), "larger clusters are ranked on the VFH of an even sample of this many points (normals from the whole cluster); the accepted one gets its exact signature; 0: every cluster exact"),
        ParamSpec::new("size_weight", ParamValue::Double(d.size_weight), "weight of the difference in cluster height (per metre) added to the L1 VFH distance"),
        ParamSpec::new("bottom_weight", ParamValue::Double(d.bottom_weight), "weight of the difference in the cluster's lowest point (per metre) added to the distance (libraries of version 2)"),
        ParamSpec::new("length_weight", ParamValue::Double(d.length_weight), "weight of the difference in the cluster's length along its main horizontal axis (per metre) added to the distance (libraries of version 2)"),
        ParamSpec::new("width_weight", ParamValue::Double(d.width_weight), "weight of the difference in the cluster's width across its main horizontal axis (per metre) added to the distance (libraries of version 2)"),
        ParamSpec::new("viewpoint", ParamValue::DoubleArray(d.viewpoint.to_vec()), "the camera in the clusters' frame, metres (segmenter ground frame: [0, 0, camera height])"),
        ParamSpec::new("search", ParamValue::String("linear".into()), "exact nearest-neighbour search: linear or kdtree"),
        ParamSpec::new("model_file", ParamValue::String(d.model_file.clone()), "animal model file (boosted trees, vfh_library build --model); empty: the model shipped with the package; none: the library's votes alone decide"),
        ParamSpec::new("model_min", ParamValue::Double(d.model_min), "the model's likeliest cluster, at least this likely an animal, is accepted instead of the votes' choice when that one is less than model_ratio as likely (or there is none)"),
        ParamSpec::new("model_ratio", ParamValue::Double(d.model_ratio), "see model_min"),
        ParamSpec::new("model_reject", ParamValue::Double(d.model_reject), "the votes' choice is rejected when the model gives it less than this probability of being an animal (and no cluster reaches model_min); 0: never"),
        ParamSpec::new("front_ratio", ParamValue::Double(d.front_ratio), "the choice gives way to a cluster in front of it (bearings overlapping, more than behind_m nearer) with an animal entry among its k neighbours that the model gives at least model_min and at least this share of the choice's probability (the animal in front; the one it hides is a second animal); 0 (or behind_m 0): off"),
    ];
    with_ranges(specs, &RANGES)
}

/// The limits of the classifier's numeric parameters.
pub const RANGES: [(&str, ParamRange); 25] = [
    ("model_reject", double_range(0.0, 1.0)),
    ("front_ratio", double_range(0.0, 1.0)),
    ("model_min", double_range(0.0, 1.0)),
    ("model_ratio", double_range(0.0, 1.0)),
    ("min_votes", int_range(1, 100)),
    ("solid_fill", double_range(0.0, 10.0)),
    ("behind_m", double_range(0.0, 100.0)),
    ("standing_m", double_range(-10.0, 10.0)),
    ("standing_bonus", int_range(0, 100)),
    ("sample_points", int_range(0, 1_000_000)),
    ("min_top_m", double_range(0.0, 100.0)),
    ("min_thickness", double_range(0.0, 1.0)),
    ("min_length_m", double_range(0.0, 100.0)),
    ("upright_ratio", double_range(0.01, 1000.0)),
    ("upright_width_ratio", double_range(0.0, 1.0)),
    ("species_width_weight", double_range(0.0, 10000.0)),
    ("max_distance", double_range(0.001, 1000.0)),
    ("max_top_m", double_range(0.01, 100.0)),
    ("max_length_m", double_range(0.01, 100.0)),
    ("size_weight", double_range(0.0, 10000.0)),
    ("bottom_weight", double_range(0.0, 10000.0)),
    ("length_weight", double_range(0.0, 10000.0)),
    ("width_weight", double_range(0.0, 10000.0)),
    ("k", int_range(1, 100)),
    ("min_points", int_range(2, 1_000_000)),
];

/// Why a frame could not be classified.
#[derive(Debug, Error)]
pub enum ClassifyError {
    /// The library could not be read.
    #[error("VFH library {path}: {source}")]
    Library {
        /// The file.
        path: String,
        /// What is wrong.
        source: LibraryError,
    },
    /// The library file could not be opened.
    #[error("VFH library {path}: {reason}")]
    LibraryFile {
        /// The file.
        path: String,
        /// The I/O error.
        reason: String,
    },
    /// The animal model could not be read or does not fit.
    #[error("animal model {path}: {reason}")]
    Model {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The clusters cloud has no `label` field.
    #[error("the clusters cloud has no uint32 `label` field (the segmenter's output is needed)")]
    NoLabel,
    /// Normal estimation failed.
    #[error("normals: {0}")]
    Normals(#[from] NormalError),
    /// The VFH failed.
    #[error("VFH: {0}")]
    Vfh(#[from] VfhError),
}

/// What the classifier decided about one cluster.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The segmenter's label.
    pub label: u32,
    /// Points in the cluster.
    pub points: usize,
    /// The nearest entry's class (`None`: too small, or no finite normals).
    pub class: Option<String>,
    /// The nearest entry's species.
    pub species: Option<String>,
    /// L1 distance to the nearest entry.
    pub distance: f64,
    /// Share of the `k` nearest entries within `max_distance` that agree with the nearest
    /// on class and species (0 when the nearest is beyond `max_distance`).
    pub confidence: f64,
    /// Animal entries among the `k` nearest within `max_distance`.
    pub animal_votes: usize,
    /// True when at least `min_votes` of the `k` nearest within `max_distance` are
    /// animal entries: the cluster may be the animal.
    pub candidate: bool,
    /// True when the cluster reaches down to the ground (lowest point under
    /// `standing_m`).
    pub standing: bool,
    /// Horizontal distance from the viewpoint to the cluster's centroid, metres.
    pub range_m: f64,
    /// Its silhouette's low fill ([`Silhouette::low_fill`]; NaN: not computed, the
    /// cluster is no candidate).
    pub low_fill: f64,
    /// True when it stands with a full side down to the ground (`solid_fill`).
    pub solid: bool,
    /// True for a candidate behind a nearer, not solid candidate (`behind_m`).
    pub behind: bool,
    /// The animal model's probability that the cluster is the animal (NaN: no model, or
    /// the cluster failed the shape test).
    pub animal_probability: f64,
    /// True for the one accepted cluster of the frame.
    pub accepted: bool,
    /// True when it was judged with its pieces joined ([`Classifier::classify_with_pieces`]):
    /// no cluster alone was accepted, and this one with its pieces was.
    pub with_pieces: bool,
}

/// A loaded classifier.
#[derive(Debug)]
pub struct Classifier {
    /// Its parameters.
    pub params: ClassifierParams,
    library: Library,
    model: Option<Model>,
}

impl Classifier {
    /// Loads the library `params` name (and builds its tree for [`Search::KdTree`]).
    pub fn new(params: ClassifierParams) -> Result<Classifier, ClassifyError> {
        let (path, text) = if params.library_file.is_empty() {
            ("(shipped default)".to_string(), DEFAULT_LIBRARY.to_string())
        } else {
            let text = std::fs::read_to_string(Path::new(&params.library_file)).map_err(|e| {
                ClassifyError::LibraryFile {
                    path: params.library_file.clone(),
                    reason: e.to_string(),
                }
            })?;
            (params.library_file.clone(), text)
        };
        let library =
            Library::from_text(&text).map_err(|source| ClassifyError::Library { path, source })?;
        Classifier::with_library(params, library)
    }

    /// The animal model in use, if any.
    pub fn model(&self) -> Option<&Model> {
        self.model.as_ref()
    }

    /// Replaces the animal model (`None`: the votes alone decide); its features must be
    /// [`model_feature_names`].
    pub fn set_model(&mut self, model: Option<Model>) -> Result<(), ClassifyError> {
        if let Some(m) = &model {
            check_model("(in memory)", m)?;
        }
        self.model = model;
        Ok(())
    }

    /// A classifier over a library already loaded.
    pub fn with_library(
        params: ClassifierParams,
        mut library: Library,
    ) -> Result<Classifier, ClassifyError> {
        library.set_weights(params.scale_weights());
        if params.search == Search::KdTree {
            library
                .build_tree()
                .map_err(|source| ClassifyError::Library {
                    path: "(in memory)".into(),
                    source,
                })?;
        }
        let model = load_model(&params.model_file)?;
        Ok(Classifier {
            params,
            library,
            model,
        })
    }

    /// The library.
    pub fn library(&self) -> &Library {
        &self.library
    }

    /// The viewpoint as `f32`.
    pub fn viewpoint(&self) -> [f32; 3] {
        self.params.viewpoint.map(|v| v as f32)
    }

    /// The VFH of a cluster seen from `viewpoint`, normals estimated as the library's.
    pub fn signature(
        &self,
        points: &[[f32; 3]],
        viewpoint: [f32; 3],
    ) -> Result<Vfh, ClassifyError> {
        signature(points, self.library.normal_radius_m, viewpoint)
    }

    /// The nearest entries and the decision for one cluster's signature and scale (not
    /// yet accepted).
    pub fn judge(&self, sig: &Vfh, scale: &Scale) -> (Vec<Neighbour>, Decision) {
        let near = self
            .library
            .nearest(sig, scale, self.params.k, self.params.search);
        let entries = self.library.entries();
        let first = &entries[near[0].index];
        let within: Vec<&Neighbour> = near
            .iter()
            .filter(|n| f64::from(n.distance) <= self.params.max_distance)
            .collect();
        let agree = within
            .iter()
            .filter(|n| {
                let e = &entries[n.index];
                e.class == first.class && e.species == first.species
            })
            .count();
        let animal_votes = within
            .iter()
            .filter(|n| entries[n.index].is_animal())
            .count();
        let candidate = animal_votes >= self.params.min_votes.max(1);
        // The species: of a candidate, the most common among its `k` nearest animal
        // entries by the signature, the height and the width (ties: the nearer's); of
        // another cluster, the most common among the animal entries within reach, or
        // without any the nearest entry's.
        let mut species = first.species.clone();
        if candidate {
            let w = ScaleWeights {
                top: self.params.size_weight as f32,
                bottom: 0.0,
                length: 0.0,
                width: self.params.species_width_weight as f32,
            };
            let animals = self.library.nearest_animals(sig, scale, self.params.k, &w);
            let mut votes: Vec<(String, usize)> = Vec::new();
            for n in &animals {
                if let Some(s) = &entries[n.index].species {
                    match votes.iter_mut().find(|(v, _)| v == s) {
                        Some(v) => v.1 += 1,
                        None => votes.push((s.clone(), 1)),
                    }
                }
            }
            if let Some((s, _)) = votes.iter().rev().max_by_key(|(_, n)| *n) {
                species = Some(s.clone());
            }
        } else {
            let mut votes: Vec<(String, usize)> = Vec::new();
            for n in &within {
                let e = &entries[n.index];
                if let (true, Some(s)) = (e.is_animal(), &e.species) {
                    match votes.iter_mut().find(|(v, _)| v == s) {
                        Some(v) => v.1 += 1,
                        None => votes.push((s.clone(), 1)),
                    }
                }
            }
            if let Some((s, _)) = votes.iter().rev().max_by_key(|(_, n)| *n) {
                species = Some(s.clone());
            }
        }
        let decision = Decision {
            label: 0,
            points: 0,
            class: Some(first.class.clone()),
            species,
            distance: f64::from(near[0].distance),
            confidence: if candidate {
                animal_votes as f64 / self.params.k as f64
            } else {
                agree as f64 / self.params.k as f64
            },
            animal_votes,
            candidate,
            standing: false,
            range_m: f64::NAN,
            low_fill: f64::NAN,
            solid: false,
            behind: false,
            animal_probability: f64::NAN,
            accepted: false,
            with_pieces: false,
        };
        (near, decision)
    }

    /// Decides every cluster of a segmenter output (`label` field) seen from `viewpoint`;
    /// at most one is accepted: the nearest to an animal entry within `max_distance`.
    pub fn classify(
        &self,
        clusters: &Cloud,
        viewpoint: [f32; 3],
    ) -> Result<Vec<Decision>, ClassifyError> {
        let labels = clusters
            .field("label")
            .ok_or(ClassifyError::NoLabel)?
            .to_u32_vec();
        let mut groups: std::collections::BTreeMap<u32, Vec<[f32; 3]>> = Default::default();
        for (p, &l) in clusters.points().iter().zip(&labels) {
            if p.iter().all(|c| c.is_finite()) {
                groups.entry(l).or_default().push(*p);
            }
        }
        let mut decisions = Vec::with_capacity(groups.len());
        let mut clouds = Vec::with_capacity(groups.len());
        let mut outlines = Vec::with_capacity(groups.len());
        let cap = self.params.sample_points;
        for (label, points) in groups {
            let shape = shape_features(&points);
            let scale = shape.scale();
            let sampled = ranked_on_sample(points.len(), cap);
            let judged = if points.len() < self.params.min_points || !self.plausible(&shape) {
                None
            } else {
                match ranking_signature(&points, cap, self.library.normal_radius_m, viewpoint) {
                    Ok(sig) => Some((self.judge(&sig, &scale).1, sig)),
                    Err(ClassifyError::Vfh(VfhError::TooFewPoints { .. })) => None,
                    Err(e) => return Err(e),
                }
            };
            let (judged, ranked_sig) = match judged {
                Some((d, sig)) => (Some(d), Some(sig)),
                None => (None, None),
            };
            let mut d = judged.unwrap_or(Decision {
                label,
                points: 0,
                class: None,
                species: None,
                distance: f64::INFINITY,
                confidence: 0.0,
                animal_votes: 0,
                candidate: false,
                standing: false,
                range_m: f64::NAN,
                low_fill: f64::NAN,
                solid: false,
                behind: false,
                animal_probability: f64::NAN,
                accepted: false,
                with_pieces: false,
            });
            d.label = label;
            d.standing = f64::from(shape.bottom_m) < self.params.standing_m;
            d.points = points.len();
            d.range_m = horizontal_range(&points, viewpoint);
            let outline = (d.candidate || (self.model.is_some() && ranked_sig.is_some()))
                .then(|| silhouette(&points, viewpoint));
            if let (Some(model), Some(sig), Some(o)) = (&self.model, &ranked_sig, &outline) {
                d.animal_probability = model.probability(&model_features(&shape, o, sig));
            }
            if let (true, Some(o)) = (d.candidate, &outline) {
                d.low_fill = f64::from(o.low_fill());
                d.solid = d.standing
                    && self.params.solid_fill > 0.0
                    && d.low_fill >= self.params.solid_fill;
            }
            outlines.push(outline);
            decisions.push(d);
            clouds.push((points, scale, sampled));
        }
        // A candidate behind a nearer one that is not solid: a second animal.
        if self.params.behind_m > 0.0 {
            let behind: Vec<bool> = (0..decisions.len())
                .map(|i| {
                    let (true, Some(b)) = (decisions[i].candidate, &outlines[i]) else {
                        return false;
                    };
                    (0..decisions.len()).any(|j| {
                        j != i
                            && decisions[j].candidate
                            && !decisions[j].solid
                            && outlines[j].as_ref().is_some_and(|a| {
                                f64::from(b.near_m - a.near_m) > self.params.behind_m
                                    && bearings_overlap(a, b)
                            })
                    })
                })
                .collect();
            for (d, b) in decisions.iter_mut().zip(behind) {
                d.behind = b;
            }
        }
        // The candidate with the most animal entries among its neighbours, a standing
        // one's counted with the bonus unless it is solid or behind another; ties: the
        // nearer (a second animal is behind the first), then the larger.
        let score = |d: &Decision| {
            d.animal_votes
                + if d.standing && !d.solid && !d.behind {
                    self.params.standing_bonus
                } else {
                    0
                }
        };
        let best = decisions
            .iter()
            .enumerate()
            .filter(|(_, d)| d.candidate)
            .max_by(|a, b| {
                score(a.1)
                    .cmp(&score(b.1))
                    .then(b.1.range_m.total_cmp(&a.1.range_m))
                    .then(a.1.points.cmp(&b.1.points))
            })
            .map(|(i, _)| i);
        // The animal model's likeliest cluster (ties: the first) replaces the votes'
        // choice when it is likely enough and the votes' choice much less likely, or
        // there is none.
        let likeliest = decisions
            .iter()
            .enumerate()
            .filter(|(_, d)| d.animal_probability.is_finite())
            .fold(None::<(usize, f64)>, |acc, (i, d)| match acc {
                Some((_, p)) if p >= d.animal_probability => acc,
                _ => Some((i, d.animal_probability)),
            });
        let best = match likeliest {
            Some((i, p))
                if p >= self.params.model_min
                    && best.is_none_or(|b| {
                        let q = decisions[b].animal_probability;
                        q.is_nan() || q < self.params.model_ratio * p
                    }) =>
            {
                Some(i)
            }
            _ => best.filter(|&b| {
                let q = decisions[b].animal_probability;
                q.is_nan() || q >= self.params.model_reject
            }),
        };
        // A likely animal in front of the choice, partly hiding it, is the animal; the
        // choice a second one behind it.
        let best = best.map(|b| self.in_front(&decisions, &outlines, b).unwrap_or(b));
        if let Some(i) = best {
            // The accepted cluster's own, exact signature (PCL's, every point) gives its
            // species, distance and confidence when it was ranked on a sample.
            let (points, scale, sampled) = &clouds[i];
            if *sampled {
                let sig = self.signature(points, viewpoint)?;
                let exact = self.judge(&sig, scale).1;
                let d = &mut decisions[i];
                // When the exact signature has no animal entry within reach, the
                // sample's species stands.
                if exact.animal_votes > 0 {
                    d.class = exact.class;
                    d.species = exact.species;
                    d.distance = exact.distance;
                    d.confidence = exact.confidence;
                    d.animal_votes = exact.animal_votes;
                }
            }
            decisions[i].accepted = true;
        }
        Ok(decisions)
    }
}

impl Classifier {
    /// [`Classifier::classify`], and when it accepts no cluster, every cluster that has
    /// pieces to join ([`crate::segment::pieces`]: the strips a crush's rails cut an
    /// animal into, a leg clutter split off) judged again with them, all such objects
    /// decided as one frame: the one accepted is accepted under its own cluster's label
    /// (`with_pieces`), which the pieces join again downstream. `pieces.join_m` 0: no
    /// second round.
    pub fn classify_with_pieces(
        &self,
        clusters: &Cloud,
        viewpoint: [f32; 3],
        pieces: &crate::segment::pieces::PieceParams,
    ) -> Result<Vec<Decision>, ClassifyError> {
        let mut decisions = self.classify(clusters, viewpoint)?;
        if pieces.join_m <= 0.0 || decisions.iter().any(|d| d.accepted) {
            return Ok(decisions);
        }
        // The clusters' points, grouped once (by label, ascending).
        let groups =
            crate::segment::pieces::label_groups(clusters).map_err(|_| ClassifyError::NoLabel)?;
        let (mut points, mut labels) = (Vec::new(), Vec::new());
        for (&label, object) in &groups {
            let others: Vec<Vec<usize>> = groups
                .iter()
                .filter(|(l, _)| **l != label)
                .map(|(_, g)| g.clone())
                .collect();
            let (joined, n) =
                crate::segment::pieces::join_pieces(clusters.points(), object, &others, pieces);
            if n > 0 {
                points.extend(joined.iter().map(|&i| clusters.points()[i]));
                labels.resize(points.len(), label);
            }
        }
        if points.is_empty() {
            return Ok(decisions);
        }
        let objects = Cloud::new(points)
            .with_field(crate::cloud::Field::from_u32("label", &labels))
            .map_err(|_| ClassifyError::NoLabel)?;
        let judged = self.classify(&objects, viewpoint)?;
        if let Some(j) = judged.into_iter().find(|j| j.accepted) {
            if let Some(d) = decisions.iter_mut().find(|d| d.label == j.label) {
                *d = Decision {
                    points: d.points,
                    with_pieces: true,
                    ..j
                };
            }
        }
        Ok(decisions)
    }

    /// The nearest cluster in front of `chosen` (bearings overlapping, its nearest point
    /// more than `behind_m` nearer) with an animal entry among its neighbours that the
    /// model gives at least `model_min` and at least `front_ratio` of the choice's
    /// probability; `None` when there is none, or the rule is off.
    fn in_front(
        &self,
        decisions: &[Decision],
        outlines: &[Option<Silhouette>],
        chosen: usize,
    ) -> Option<usize> {
        let p = &self.params;
        if p.front_ratio <= 0.0 || p.behind_m <= 0.0 {
            return None;
        }
        let behind = outlines.get(chosen)?.as_ref()?;
        let q = decisions[chosen].animal_probability;
        decisions
            .iter()
            .zip(outlines)
            .enumerate()
            .filter(|&(j, (d, o))| {
                j != chosen
                    && d.animal_votes > 0
                    && d.animal_probability >= p.model_min
                    && (q.is_nan() || d.animal_probability >= p.front_ratio * q)
                    && o.as_ref().is_some_and(|a| {
                        f64::from(behind.near_m - a.near_m) > p.behind_m
                            && bearings_overlap(a, behind)
                    })
            })
            .min_by(|a, b| a.1 .0.range_m.total_cmp(&b.1 .0.range_m))
            .map(|(j, _)| j)
    }

    /// The cheap shape test before any normal is estimated: false for a cluster no
    /// animal could be (too high, too long, too short, flat like a wall or a floor, too
    /// low, or upright and thin like a standing person).
    pub fn plausible(&self, g: &ShapeFeatures) -> bool {
        let length = f64::from(g.length_m);
        let upright = f64::from(g.top_m) > self.params.upright_ratio * length
            && f64::from(g.width_m) < self.params.upright_width_ratio * length;
        f64::from(g.top_m) <= self.params.max_top_m
            && f64::from(g.diagonal_m) <= self.params.max_length_m
            && f64::from(g.thickness()) >= self.params.min_thickness
            && f64::from(g.top_m) >= self.params.min_top_m
            && length >= self.params.min_length_m
            && !upright
    }
}

/// The animal model a `model_file` parameter names: `""` the shipped one, `none` none.
fn load_model(file: &str) -> Result<Option<Model>, ClassifyError> {
    let (path, text) = match file {
        "none" => return Ok(None),
        "" => ("(shipped default)", DEFAULT_MODEL.to_string()),
        file => (
            file,
            std::fs::read_to_string(file).map_err(|e| ClassifyError::Model {
                path: file.to_string(),
                reason: e.to_string(),
            })?,
        ),
    };
    let model = Model::from_text(&text).map_err(|e: BoostError| ClassifyError::Model {
        path: path.to_string(),
        reason: e.to_string(),
    })?;
    check_model(path, &model)?;
    Ok(Some(model))
}

/// An error unless `model` reads [`model_feature_names`], in order.
fn check_model(path: &str, model: &Model) -> Result<(), ClassifyError> {
    let want = model_feature_names();
    if model.features() != want.as_slice() {
        return Err(ClassifyError::Model {
            path: path.to_string(),
            reason: format!(
                "its {} features are not the classifier's {} ({}, ...)",
                model.features().len(),
                want.len(),
                want[..3].join(", ")
            ),
        });
    }
    Ok(())
}

/// Names of the animal model's features, in the order of [`model_features`].
pub fn model_feature_names() -> Vec<String> {
    let mut names: Vec<String> = [
        "top_m",
        "bottom_m",
        "length_m",
        "width_m",
        "diagonal_m",
        "sigma0_m",
        "sigma1_m",
        "sigma2_m",
        "normal_z",
        "silhouette_low",
        "silhouette_trunk",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    names.extend((0..SILHOUETTE_BANDS).map(|b| format!("silhouette_band{b}")));
    names.extend((0..super::vfh::VFH_LEN).map(|b| format!("vfh{b}")));
    names
}

/// The animal model's features of a cluster: its shape, its silhouette and its ranking
/// signature (the one the library is searched with). Nothing that depends on the
/// installation rather than the object (the point count, the range, the camera's
/// height) is among them.
pub fn model_features(shape: &ShapeFeatures, outline: &Silhouette, sig: &Vfh) -> Vec<f32> {
    let mut x = vec![
        shape.top_m,
        shape.bottom_m,
        shape.length_m,
        shape.width_m,
        shape.diagonal_m,
        shape.sigma[0],
        shape.sigma[1],
        shape.sigma[2],
        shape.normal_z,
        f32::from(outline.low),
        f32::from(outline.trunk),
    ];
    x.extend(outline.bands.iter().map(|&b| f32::from(b)));
    x.extend_from_slice(&sig.0);
    x
}

/// True when a cluster of `points` points is ranked on the signature of a sample of
/// `sample_points` (0: never).
pub fn ranked_on_sample(points: usize, sample_points: usize) -> bool {
    sample_points > 0 && points > sample_points
}

/// The signature a cluster is ranked on (the library searched with, the model fed): of an
/// even sample of `sample_points` points for a larger cluster ([`sampled_signature`]),
/// else of every point ([`signature`]); normals within `normal_radius_m` towards
/// `viewpoint`.
pub fn ranking_signature(
    points: &[[f32; 3]],
    sample_points: usize,
    normal_radius_m: f64,
    viewpoint: [f32; 3],
) -> Result<Vfh, ClassifyError> {
    if ranked_on_sample(points.len(), sample_points) {
        sampled_signature(points, sample_points, normal_radius_m, viewpoint)
    } else {
        signature(points, normal_radius_m, viewpoint)
    }
}

/// A cluster's model features as the classifier computes them, given its `shape` and its
/// `exact` signature (every point's, normals within `normal_radius_m` towards
/// `viewpoint`; the ranking signature is computed only for a cluster ranked on a sample):
/// what `vfh_library build --model` trains on.
pub fn cluster_model_features(
    points: &[[f32; 3]],
    viewpoint: [f32; 3],
    normal_radius_m: f64,
    sample_points: usize,
    shape: &ShapeFeatures,
    exact: &Vfh,
) -> Result<Vec<f32>, ClassifyError> {
    let sampled;
    let ranked = if ranked_on_sample(points.len(), sample_points) {
        sampled = sampled_signature(points, sample_points, normal_radius_m, viewpoint)?;
        &sampled
    } else {
        exact
    };
    Ok(model_features(
        shape,
        &silhouette(points, viewpoint),
        ranked,
    ))
}

/// True when the bearing intervals of two silhouettes (seen from the same camera)
/// overlap.
fn bearings_overlap(a: &Silhouette, b: &Silhouette) -> bool {
    use std::f32::consts::PI;
    let mut delta = b.centre_bearing - a.centre_bearing;
    if delta > PI {
        delta -= 2.0 * PI;
    } else if delta < -PI {
        delta += 2.0 * PI;
    }
    a.bearing[1].min(b.bearing[1] + delta) > a.bearing[0].max(b.bearing[0] + delta)
}

/// Horizontal (x, y) distance from `viewpoint` to the centroid of `points`.
fn horizontal_range(points: &[[f32; 3]], viewpoint: [f32; 3]) -> f64 {
    let n = points.len().max(1) as f64;
    let (mut x, mut y) = (0.0, 0.0);
    for p in points {
        x += f64::from(p[0]);
        y += f64::from(p[1]);
    }
    (x / n - f64::from(viewpoint[0])).hypot(y / n - f64::from(viewpoint[1]))
}

/// The highest z of a cluster and the diagonal of its horizontal bounding box, metres.
pub fn extent(points: &[[f32; 3]]) -> (f32, f32) {
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    let mut top = f32::NEG_INFINITY;
    for p in points {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
        top = top.max(p[2]);
    }
    let (dx, dy) = (hi[0] - lo[0], hi[1] - lo[1]);
    (top, (dx * dx + dy * dy).sqrt())
}

/// The VFH of `points` (PCL's defaults) seen from `viewpoint`, normals by PCA within
/// `normal_radius_m` flipped towards the viewpoint.
pub fn signature(
    points: &[[f32; 3]],
    normal_radius_m: f64,
    viewpoint: [f32; 3],
) -> Result<Vfh, ClassifyError> {
    let normals = estimate_normals(
        points,
        &NormalParams {
            k: 0,
            radius: normal_radius_m,
        },
        viewpoint,
    )?;
    let n: Vec<[f32; 3]> = normals.iter().map(|n| n.normal).collect();
    Ok(vfh(
        points,
        &n,
        &VfhParams {
            viewpoint,
            ..VfhParams::default()
        },
    )?)
}

/// The VFH of an evenly spread sample of at most `cap` of `points` (every
/// `ceil(n / cap)`-th), each sampled point's normal estimated from all its neighbours in
/// `points` (so the sample's normals are exactly those of the whole cluster): a cheaper
/// approximation of the cluster's signature for ranking large clusters.
pub fn sampled_signature(
    points: &[[f32; 3]],
    cap: usize,
    normal_radius_m: f64,
    viewpoint: [f32; 3],
) -> Result<Vfh, ClassifyError> {
    let stride = points.len().div_ceil(cap.max(1)).max(1);
    let radius = normal_radius_m as f32;
    if !(radius.is_finite() && radius > 0.0) || stride == 1 {
        return signature(points, normal_radius_m, viewpoint);
    }
    let tree = PointTree::new(points);
    let mut sample = Vec::with_capacity(points.len() / stride + 1);
    let mut normals = Vec::with_capacity(sample.capacity());
    let mut near = Vec::new();
    for p in points.iter().step_by(stride) {
        near.clear();
        near.extend(tree.within_radius(p, radius).into_iter().map(|(i, _)| i));
        let n = match fit_plane(points, &near) {
            Some(plane) => flip_towards_viewpoint(*p, plane.normal.map(|c| c as f32), viewpoint),
            None => [f32::NAN; 3],
        };
        sample.push(*p);
        normals.push(n);
    }
    Ok(vfh(
        &sample,
        &normals,
        &VfhParams {
            viewpoint,
            ..VfhParams::default()
        },
    )?)
}

/// Cheap geometric features of a cluster (ground frame: z up, ground z = 0), what the
/// decision uses beside the VFH (which is blind to scale).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ShapeFeatures {
    /// Highest z, metres.
    pub top_m: f32,
    /// Lowest z, metres.
    pub bottom_m: f32,
    /// Extent along the cluster's main horizontal axis, metres.
    pub length_m: f32,
    /// Extent across it (horizontally), metres.
    pub width_m: f32,
    /// Diagonal of the axis-aligned horizontal bounding box, metres.
    pub diagonal_m: f32,
    /// Principal standard deviations of the 3-D points, largest first, metres.
    pub sigma: [f32; 3],
    /// |z| of the direction of least variance (1: a horizontal plane, 0: a vertical one).
    pub normal_z: f32,
}

impl ShapeFeatures {
    /// The scale columns of a library entry (version 2).
    pub fn scale(&self) -> Scale {
        Scale {
            top_m: self.top_m,
            bottom_m: self.bottom_m,
            length_m: self.length_m,
            width_m: self.width_m,
        }
    }

    /// Smallest to largest principal standard deviation: near 0 for a plane or a bar.
    pub fn thickness(&self) -> f32 {
        self.sigma[2] / self.sigma[0].max(1e-6)
    }
    /// Middle to largest: near 0 for a bar or a rail.
    pub fn breadth(&self) -> f32 {
        self.sigma[1] / self.sigma[0].max(1e-6)
    }
}

/// The [`ShapeFeatures`] of `points` (not empty).
pub fn shape_features(points: &[[f32; 3]]) -> ShapeFeatures {
    let n = points.len().max(1) as f64;
    let mut mean = [0.0f64; 3];
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            mean[a] += f64::from(p[a]);
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(
            f64::from(p[0]) - mean[0],
            f64::from(p[1]) - mean[1],
            f64::from(p[2]) - mean[2],
        );
        c += d * d.transpose();
    }
    c /= n;
    let eig = nalgebra::SymmetricEigen::new(c);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let sigma = order.map(|i| eig.eigenvalues[i].max(0.0).sqrt() as f32);
    let normal_z = eig.eigenvectors.column(order[2])[2].abs() as f32;
    // The main horizontal axis from the 2x2 horizontal covariance.
    let (sxx, sxy, syy) = (c[(0, 0)], c[(0, 1)], c[(1, 1)]);
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (ca, sa) = (angle.cos() as f32, angle.sin() as f32);
    let (mut ul, mut uh, mut vl, mut vh) = (
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
    );
    for p in points {
        let u = ca * p[0] + sa * p[1];
        let v = -sa * p[0] + ca * p[1];
        ul = ul.min(u);
        uh = uh.max(u);
        vl = vl.min(v);
        vh = vh.max(v);
    }
    let (dx, dy) = (hi[0] - lo[0], hi[1] - lo[1]);
    ShapeFeatures {
        top_m: hi[2],
        bottom_m: lo[2],
        length_m: (uh - ul).max(vh - vl),
        width_m: (uh - ul).min(vh - vl),
        diagonal_m: (dx * dx + dy * dy).sqrt(),
        sigma,
        normal_z,
    }
}

/// Height bands of a [`Silhouette`]: tenths of the cluster's top.
pub const SILHOUETTE_BANDS: usize = 10;
/// Width of the lateral bins a [`Silhouette`] counts, metres.
pub const SILHOUETTE_BIN_M: f32 = 0.05;

/// How a cluster's points spread over its height as the camera sees it (ground frame,
/// z up, ground z = 0): the silhouette's width, band by band, and where it is.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Silhouette {
    /// Per height band (band `b`: `b / 10` to `(b + 1) / 10` of the top above the
    /// ground), the occupied lateral bins (`SILHOUETTE_BIN_M` wide, across the camera's
    /// line of sight to the cluster).
    pub bands: [u16; SILHOUETTE_BANDS],
    /// Occupied lateral bins between 0.1 and 0.35 of the top: where legs are, under a
    /// trunk.
    pub low: u16,
    /// Occupied lateral bins between 0.55 and 0.85 of the top: where the trunk is.
    pub trunk: u16,
    /// The bearing interval (radians, from the camera, relative to the bearing of the
    /// cluster's centroid): its left and right edges.
    pub bearing: [f32; 2],
    /// The bearing of the centroid (radians, from the camera).
    pub centre_bearing: f32,
    /// The smallest horizontal distance from the camera to a point, metres.
    pub near_m: f32,
}

impl Silhouette {
    /// The lower side's width against the trunk's (`low / trunk`): near 1 for a full
    /// side down to the ground (a bale, a bin, a wall), well under 1 for legs under a
    /// trunk, 0 when the lower part is hidden.
    pub fn low_fill(&self) -> f32 {
        f32::from(self.low) / f32::from(self.trunk.max(1))
    }
}

/// The [`Silhouette`] of `points` seen from `viewpoint` (both in the ground frame).
pub fn silhouette(points: &[[f32; 3]], viewpoint: [f32; 3]) -> Silhouette {
    use std::f64::consts::PI;
    let mut out = Silhouette::default();
    if points.is_empty() {
        return out;
    }
    let (vx, vy) = (f64::from(viewpoint[0]), f64::from(viewpoint[1]));
    let n = points.len() as f64;
    let (mut cx, mut cy, mut top) = (0.0f64, 0.0f64, f32::NEG_INFINITY);
    for p in points {
        cx += f64::from(p[0]) - vx;
        cy += f64::from(p[1]) - vy;
        top = top.max(p[2]);
    }
    let (cx, cy) = (cx / n, cy / n);
    let range = cx.hypot(cy).max(1e-6);
    let centre = cy.atan2(cx);
    // The horizontal direction across the line of sight.
    let (ax, ay) = (-cy / range, cx / range);
    let top = top.max(1e-3);
    // (band; lateral bin; height range: 1 low, 2 trunk, 0 neither), deduplicated.
    let mut keyed: Vec<(u8, i64, u8)> = Vec::with_capacity(points.len());
    let (mut lo, mut hi, mut near) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
    for p in points {
        let (dx, dy) = (f64::from(p[0]) - vx, f64::from(p[1]) - vy);
        let mut b = dy.atan2(dx) - centre;
        if b > PI {
            b -= 2.0 * PI;
        } else if b < -PI {
            b += 2.0 * PI;
        }
        lo = lo.min(b);
        hi = hi.max(b);
        near = near.min(dx.hypot(dy));
        let s = (dx - cx) * ax + (dy - cy) * ay;
        let bin = (s / f64::from(SILHOUETTE_BIN_M)).floor() as i64;
        let f = (p[2] / top).clamp(0.0, 1.0);
        let band = ((f * SILHOUETTE_BANDS as f32) as usize).min(SILHOUETTE_BANDS - 1) as u8;
        let range = if (0.1..0.35).contains(&f) {
            1
        } else if (0.55..0.85).contains(&f) {
            2
        } else {
            0
        };
        keyed.push((band, bin, range));
    }
    keyed.sort_unstable();
    keyed.dedup();
    for (i, &(band, bin, _)) in keyed.iter().enumerate() {
        if i == 0 || keyed[i - 1].0 != band || keyed[i - 1].1 != bin {
            let b = usize::from(band);
            out.bands[b] = out.bands[b].saturating_add(1);
        }
    }
    let occupied = |range: u8| -> u16 {
        let mut bins: Vec<i64> = keyed.iter().filter(|k| k.2 == range).map(|k| k.1).collect();
        bins.sort_unstable();
        bins.dedup();
        u16::try_from(bins.len()).unwrap_or(u16::MAX)
    };
    out.low = occupied(1);
    out.trunk = occupied(2);
    out.bearing = [lo as f32, hi as f32];
    out.centre_bearing = centre as f32;
    out.near_m = near as f32;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The surface of an axis-aligned box standing on the ground, every 2 cm.
    fn box_points(length: f32, width: f32, height: f32, lift: f32) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        let step = 0.02;
        let n = |x: f32| (x / step).round() as usize;
        for i in 0..=n(length) {
            for k in 0..=n(height) {
                let (x, z) = (i as f32 * step, lift + k as f32 * step);
                v.push([x, 0.0, z]);
                v.push([x, width, z]);
            }
        }
        for j in 0..=n(width) {
            for k in 0..=n(height) {
                let (y, z) = (j as f32 * step, lift + k as f32 * step);
                v.push([0.0, y, z]);
                v.push([length, y, z]);
            }
        }
        v
    }

    #[test]
    fn a_likely_animal_in_front_of_the_choice_takes_its_place() {
        let c = Classifier::new(ClassifierParams::default()).expect("the shipped library loads");
        let decision = |votes, p| Decision {
            label: 0,
            points: 500,
            class: None,
            species: None,
            distance: 100.0,
            confidence: 0.0,
            animal_votes: votes,
            candidate: votes >= 3,
            standing: true,
            range_m: f64::NAN,
            low_fill: f64::NAN,
            solid: false,
            behind: false,
            animal_probability: p,
            accepted: false,
            with_pieces: false,
        };
        let seen = |bearing: [f32; 2], near_m| {
            Some(Silhouette {
                bearing,
                near_m,
                ..Silhouette::default()
            })
        };
        // 0: the votes' choice, 3.4 m away; 1: a likely animal in front of it, partly
        // hiding it; 2: a likelier cluster beside the view, nearer still.
        let decisions = [decision(9, 0.9), decision(2, 0.85), decision(2, 0.99)];
        let outlines = [
            seen([-0.2, 0.2], 3.4),
            seen([-0.1, 0.3], 1.8),
            seen([0.5, 0.7], 1.0),
        ];
        assert_eq!(c.in_front(&decisions, &outlines, 0), Some(1));
        // Not in front: too little nearer, or not overlapping the choice's bearings.
        let close = [outlines[0], seen([-0.1, 0.3], 3.2), outlines[2]];
        assert_eq!(c.in_front(&decisions, &close, 0), None);
        // Less likely than front_ratio of the choice, or no animal entry among its
        // neighbours (a bale the model took for an animal), or the rule off.
        let unlikely = [decisions[0].clone(), decision(2, 0.6), decisions[2].clone()];
        assert_eq!(c.in_front(&unlikely, &outlines, 0), None);
        let no_votes = [
            decisions[0].clone(),
            decision(0, 0.95),
            decisions[2].clone(),
        ];
        assert_eq!(c.in_front(&no_votes, &outlines, 0), None);
        let off = Classifier::new(ClassifierParams {
            front_ratio: 0.0,
            ..ClassifierParams::default()
        })
        .expect("loads");
        assert_eq!(off.in_front(&decisions, &outlines, 0), None);
    }

    #[test]
    fn the_shape_test_rejects_upright_thin_and_short_clusters() {
        let c = Classifier::new(ClassifierParams::default()).expect("the shipped library loads");
        let plausible = |l, w, h, lift| c.plausible(&shape_features(&box_points(l, w, h, lift)));
        // a cow from the side, and end-on (as wide as long)
        assert!(plausible(1.8, 0.5, 1.4, 0.0));
        assert!(plausible(0.6, 0.5, 1.4, 0.0));
        // a standing person: 1.7 m tall, 0.5 m across, 0.2 m deep
        assert!(!plausible(0.5, 0.2, 1.7, 0.0));
        // a piece split off an animal: 0.2 m long
        assert!(!plausible(0.2, 0.15, 0.9, 0.0));
        // off: the upright test needs a width share above 0
        let p = ClassifierParams {
            upright_width_ratio: 0.0,
            ..ClassifierParams::default()
        };
        let c = Classifier::new(p).expect("loads");
        assert!(c.plausible(&shape_features(&box_points(0.5, 0.2, 1.7, 0.0))));
    }

    #[test]
    fn the_silhouette_tells_legs_under_a_trunk_from_a_full_side() {
        // Seen from 4 m along -y: a box standing on the ground (a bale's full side) ...
        let camera = [0.8, -4.0, 1.2];
        let full = silhouette(&box_points(1.6, 0.6, 1.2, 0.0), camera);
        assert!(full.low_fill() > 0.9, "{full:?}");
        // ... and a trunk on four legs.
        let mut animal = box_points(1.6, 0.6, 0.6, 0.6);
        for x in [0.0f32, 0.1, 1.4, 1.5] {
            for k in 0..30 {
                animal.push([x, 0.0, k as f32 * 0.02]);
            }
        }
        let legs = silhouette(&animal, camera);
        assert!(legs.low_fill() < 0.5, "{legs:?}");
        assert!(legs.trunk >= 30, "{legs:?}");
        // Bearings: the animal spans about 22 degrees around its centre.
        let span = legs.bearing[1] - legs.bearing[0];
        assert!((span - 0.39).abs() < 0.05, "{span}");
        assert!((legs.near_m - 4.0).abs() < 0.05, "{legs:?}");
        // A box behind it overlaps its bearings; one far to the side does not.
        let shifted = |dx: f32, dy: f32| -> Silhouette {
            let b: Vec<[f32; 3]> = box_points(1.0, 0.5, 1.0, 0.0)
                .iter()
                .map(|p| [p[0] + dx, p[1] + dy, p[2]])
                .collect();
            silhouette(&b, camera)
        };
        assert!(bearings_overlap(&legs, &shifted(0.5, 2.0)));
        assert!(!bearings_overlap(&legs, &shifted(4.0, 0.0)));
        // Nothing in, nothing out.
        assert_eq!(silhouette(&[], camera), Silhouette::default());
    }

    #[test]
    fn scale_is_the_shape_features_columns() {
        let g = shape_features(&box_points(1.6, 0.4, 1.2, 0.1));
        let s = g.scale();
        assert!((s.top_m - 1.3).abs() < 1e-3, "{s:?}");
        assert!((s.bottom_m - 0.1).abs() < 1e-3, "{s:?}");
        assert!((s.length_m - 1.6).abs() < 1e-3, "{s:?}");
        assert!((s.width_m - 0.4).abs() < 1e-3, "{s:?}");
    }
}
