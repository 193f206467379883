//! The filter stage: a configurable chain of point-cloud filters (the cattle paper's
//! "filter fusion" and the sheep paper's reduction and denoising), each a pure function
//! with a parameter struct whose defaults are the papers' values.
//!
//! | stage (`chain` name) | module | PCL counterpart, semantics matched |
//! |---|---|---|
//! | `range_correction` | [`range_correction`] | none (the cattle paper's ToF fitting function, fitted by `calibrate`) |
//! | `crop` | [`mod@crop`] | `pcl::CropBox` / `PassThrough` (limits inclusive) |
//! | `statistical_outlier` | [`statistical`] | `pcl::StatisticalOutlierRemoval`, the same points kept |
//! | `radius_outlier` | [`radius`] | `pcl::RadiusOutlierRemoval`, the same points kept |
//! | `voxel_grid` | [`voxel`] | `pcl::VoxelGrid`, the same cells, centroids to 1e-5 m |
//! | `octree_reduction` | [`octree`] | none (the sheep paper's octree code) |
//! | `grid_knn_denoise` | [`grid_knn`] | none (the sheep paper's projected-grid kNN) |
//!
//! Non-finite points are removed before anything else, and every stage's output is then
//! an unorganized cloud. The exception is an organized cloud entering a chain with a crop
//! whose `keep_organized` is set: it keeps its grid (invalid and removed points NaN)
//! through crop and the outlier filters, until a voxel grid or octree reduction makes it a
//! plain list of points. Neighbour searches use an exact grid search (module `grid`)
//! (single-threaded, see `filter_bench` for its speed against PCL).

pub mod crop;
pub mod grid_knn;
pub mod octree;
pub mod radius;
pub mod range_correction;
pub mod statistical;
pub mod voxel;

pub(crate) mod grid;
mod sort;

use crate::cloud::Cloud;
use crate::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
pub use crop::{crop, CropParams, FieldRange};
pub use grid_knn::{grid_knn_denoise, GridKnnParams};
pub use octree::{octree_reduction, OctreeParams};
pub use radius::{radius_outlier, RadiusParams};
pub use range_correction::RangeCorrection;
pub use statistical::{statistical_outlier, StatisticalParams};
use thiserror::Error;
pub use voxel::{voxel_grid, VoxelParams};

/// Why a stage could not filter a cloud (the frame is dropped, the node goes on).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FilterError {
    /// The leaf is so small that the cloud spans more than 2^21 voxels along an axis.
    #[error("voxel_grid.leaf_size {leaf_size_m} m is too small for this cloud: {cells} cells along {axis} (at most 2097152)")]
    VoxelGridTooFine {
        leaf_size_m: f64,
        axis: char,
        cells: i64,
    },
    /// The octree cell is so small that more than 21 layers would be needed.
    #[error("octree_reduction.cell_size {cell_size_m} m needs more than 21 layers for this cloud's {extent_m} m extent")]
    OctreeTooDeep { cell_size_m: f64, extent_m: f64 },
    /// The crop names a field the cloud does not have.
    #[error("crop.field '{field}' is not a field of this cloud (it has: {available})")]
    MissingField { field: String, available: String },
    /// A bug: an invariant the filter relies on did not hold.
    #[error("internal error: {0}")]
    Internal(String),
}

/// One step of the chain.
#[derive(Debug, Clone, PartialEq)]
pub enum Stage {
    RangeCorrection(RangeCorrection),
    Crop(CropParams),
    StatisticalOutlier(StatisticalParams),
    RadiusOutlier(RadiusParams),
    VoxelGrid(VoxelParams),
    OctreeReduction(OctreeParams),
    GridKnnDenoise(GridKnnParams),
}

impl Stage {
    /// The names `chain` accepts.
    pub const NAMES: &'static [&'static str] = &[
        "range_correction",
        "crop",
        "statistical_outlier",
        "radius_outlier",
        "voxel_grid",
        "octree_reduction",
        "grid_knn_denoise",
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Stage::RangeCorrection(_) => "range_correction",
            Stage::Crop(_) => "crop",
            Stage::StatisticalOutlier(_) => "statistical_outlier",
            Stage::RadiusOutlier(_) => "radius_outlier",
            Stage::VoxelGrid(_) => "voxel_grid",
            Stage::OctreeReduction(_) => "octree_reduction",
            Stage::GridKnnDenoise(_) => "grid_knn_denoise",
        }
    }

    pub fn apply(&self, cloud: &Cloud) -> Result<Cloud, FilterError> {
        Ok(match self {
            Stage::RangeCorrection(c) => c.apply(cloud),
            Stage::Crop(p) => crop(cloud, p)?,
            Stage::StatisticalOutlier(p) => statistical_outlier(cloud, p),
            Stage::RadiusOutlier(p) => radius_outlier(cloud, p),
            Stage::VoxelGrid(p) => voxel_grid(cloud, p)?,
            Stage::OctreeReduction(p) => octree_reduction(cloud, p)?,
            Stage::GridKnnDenoise(p) => grid_knn_denoise(cloud, p),
        })
    }
}

/// A chain of stages applied in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    pub stages: Vec<Stage>,
}

impl Chain {
    /// True when an organized `cloud` keeps its grid through this chain's removal stages.
    pub fn keeps_grid(&self, cloud: &Cloud) -> bool {
        cloud.is_organized()
            && self
                .stages
                .iter()
                .any(|s| matches!(s, Stage::Crop(p) if p.keep_organized))
    }

    /// Runs every stage on `cloud`, after removing its non-finite points (unless it keeps
    /// its grid, see the module documentation).
    pub fn apply(&self, cloud: &Cloud) -> Result<Cloud, FilterError> {
        let mut current = if self.keeps_grid(cloud) {
            cloud.clone()
        } else {
            cloud.select(&cloud.finite_indices())
        };
        for stage in &self.stages {
            current = stage.apply(&current)?;
        }
        Ok(current)
    }

    /// The chain the parameters describe.
    pub fn from_params(p: &Params) -> Result<Chain, ParamError> {
        let mut stages = Vec::new();
        for name in p.strings("chain")? {
            stages.push(match name.as_str() {
                "range_correction" => Stage::RangeCorrection(range_correction::from_params(p)?),
                "crop" => Stage::Crop(crop_params(p)?),
                "statistical_outlier" => Stage::StatisticalOutlier(StatisticalParams {
                    mean_k: positive_usize(p, "statistical_outlier.mean_k")?,
                    stddev_mul: finite(p, "statistical_outlier.stddev_mul")?,
                }),
                "radius_outlier" => Stage::RadiusOutlier(RadiusParams {
                    radius_m: positive(p, "radius_outlier.radius")?,
                    min_neighbors: p.usize("radius_outlier.min_neighbors")?,
                }),
                "voxel_grid" => Stage::VoxelGrid(VoxelParams {
                    leaf_size_m: positive(p, "voxel_grid.leaf_size")?,
                    min_points_per_voxel: p.usize("voxel_grid.min_points_per_voxel")?,
                }),
                "octree_reduction" => Stage::OctreeReduction(octree_params(p)?),
                "grid_knn_denoise" => Stage::GridKnnDenoise(GridKnnParams {
                    k: positive_usize(p, "grid_knn_denoise.k")?,
                    cell_size_m: optional_positive(p, "grid_knn_denoise.cell_size")?,
                    max_mean_distance_m: optional_positive(
                        p,
                        "grid_knn_denoise.max_mean_distance",
                    )?,
                    stddev_mul: finite(p, "grid_knn_denoise.stddev_mul")?,
                }),
                other => {
                    return Err(ParamError::Invalid {
                        name: "chain".into(),
                        reason: format!(
                            "names an unknown filter '{other}' (known: {})",
                            Stage::NAMES.join(", ")
                        ),
                        value: format!("{:?}", p.strings("chain")?),
                    })
                }
            });
        }
        Ok(Chain { stages })
    }
}

/// Applies a filter that decides, for the finite points of `cloud` (passed in order), which
/// to keep. An organized cloud keeps its grid with the removed points set to NaN (its
/// non-finite points stay NaN); any other cloud becomes the kept points, in order.
pub(crate) fn remove_by(cloud: &Cloud, keep: impl FnOnce(&[[f32; 3]]) -> Vec<bool>) -> Cloud {
    let finite = cloud.finite_indices();
    let kept = if finite.len() == cloud.len() {
        keep(cloud.points())
    } else {
        let points: Vec<[f32; 3]> = finite.iter().map(|&i| cloud.points()[i]).collect();
        keep(&points)
    };
    debug_assert_eq!(kept.len(), finite.len());
    if cloud.is_organized() {
        let mut out = cloud.clone();
        let points = out.points_mut();
        for (&i, &k) in finite.iter().zip(&kept) {
            if !k {
                points[i] = [f32::NAN; 3];
            }
        }
        return out;
    }
    let indices: Vec<usize> = finite
        .iter()
        .zip(&kept)
        .filter(|(_, &k)| k)
        .map(|(&i, _)| i)
        .collect();
    cloud.select(&indices)
}

fn invalid(name: &str, reason: &str, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

fn finite(p: &Params, name: &str) -> Result<f64, ParamError> {
    let v = p.f64(name)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(name, "must be a finite number", v))
    }
}

fn positive(p: &Params, name: &str) -> Result<f64, ParamError> {
    let v = p.f64(name)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(name, "must be > 0", v))
    }
}

/// A length where 0 means "automatic".
fn optional_positive(p: &Params, name: &str) -> Result<Option<f64>, ParamError> {
    let v = p.f64(name)?;
    if v == 0.0 {
        Ok(None)
    } else if v.is_finite() && v > 0.0 {
        Ok(Some(v))
    } else {
        Err(invalid(name, "must be > 0 (or 0 for automatic)", v))
    }
}

fn positive_usize(p: &Params, name: &str) -> Result<usize, ParamError> {
    match p.usize(name)? {
        0 => Err(invalid(name, "must be >= 1", 0)),
        v => Ok(v),
    }
}

fn octree_params(p: &Params) -> Result<OctreeParams, ParamError> {
    let layers = p.usize("octree_reduction.layers")?;
    if layers > octree::MAX_LAYERS as usize {
        return Err(invalid("octree_reduction.layers", "must be <= 21", layers));
    }
    Ok(OctreeParams {
        layers: layers as u32,
        cell_size_m: optional_positive(p, "octree_reduction.cell_size")?,
    })
}

fn crop_params(p: &Params) -> Result<CropParams, ParamError> {
    let mut c = CropParams {
        negative: p.bool("crop.negative")?,
        keep_organized: p.bool("crop.keep_organized")?,
        ..CropParams::default()
    };
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        let lo = p.f64(&format!("crop.min_{axis}"))?;
        let hi = p.f64(&format!("crop.max_{axis}"))?;
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(ParamError::Invalid {
                name: format!("crop.min_{axis}"),
                reason: format!("must be <= crop.max_{axis} ({hi})"),
                value: lo.to_string(),
            });
        }
        c.min[i] = lo as f32;
        c.max[i] = hi as f32;
    }
    let field = p.string("crop.field")?;
    if !field.is_empty() {
        let lo = p.f64("crop.field_min")?;
        let hi = p.f64("crop.field_max")?;
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(invalid(
                "crop.field_min",
                &format!("must be <= crop.field_max ({hi})"),
                lo,
            ));
        }
        if matches!(field, "x" | "y" | "z") {
            return Err(invalid(
                "crop.field",
                "must name an extra field (use crop.min_x ... crop.max_z for coordinates)",
                field,
            ));
        }
        c.field = Some(FieldRange {
            name: field.to_string(),
            min: lo,
            max: hi,
        });
    }
    Ok(c)
}

/// The filter node's parameters, defaults from the papers.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = CropParams::default();
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    let int =
        |name: &str, v: usize, doc: &str| ParamSpec::new(name, ParamValue::Integer(v as i64), doc);
    let mut specs = vec![ParamSpec::new(
        "chain",
        ParamValue::StringArray(
            ["crop", "statistical_outlier", "voxel_grid"]
                .map(String::from)
                .to_vec(),
        ),
        "filters to apply, in order: range_correction, crop, statistical_outlier, radius_outlier, voxel_grid, \
         octree_reduction, grid_knn_denoise (default: the cattle paper's filter fusion)",
    )];
    specs.push(ParamSpec::new(
        "range_correction.file",
        ParamValue::String(String::new()),
        "range correction file written by calibrate (r_true = f(r) along each ray); empty: use range_correction.coefficients",
    ));
    specs.push(ParamSpec::new(
        "range_correction.coefficients",
        ParamValue::DoubleArray(vec![0.0, 1.0]),
        "c0, c1, ... of f(r) = c0 + c1 r + c2 r^2 + ..., m (used when range_correction.file is empty)",
    ));
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        specs.push(dbl(
            &format!("crop.min_{axis}"),
            f64::from(d.min[i]),
            &format!("crop box lower {axis} limit, m (inclusive)"),
        ));
        specs.push(dbl(
            &format!("crop.max_{axis}"),
            f64::from(d.max[i]),
            &format!("crop box upper {axis} limit, m (inclusive)"),
        ));
    }
    specs.push(ParamSpec::new(
        "crop.negative",
        ParamValue::Bool(d.negative),
        "keep the points outside the box instead",
    ));
    specs.push(ParamSpec::new(
        "crop.keep_organized",
        ParamValue::Bool(d.keep_organized),
        "an organized cloud keeps its grid through crop and the outlier filters, removed points NaN",
    ));
    specs.push(ParamSpec::new(
        "crop.field",
        ParamValue::String(String::new()),
        "also limit this extra field (e.g. intensity) to [crop.field_min, crop.field_max]; empty: none",
    ));
    specs.push(dbl(
        "crop.field_min",
        f64::NEG_INFINITY,
        "lower limit of crop.field (inclusive)",
    ));
    specs.push(dbl(
        "crop.field_max",
        f64::INFINITY,
        "upper limit of crop.field (inclusive)",
    ));
    let s = StatisticalParams::default();
    specs.push(int(
        "statistical_outlier.mean_k",
        s.mean_k,
        "neighbours whose mean distance is compared (PCL's meanK)",
    ));
    specs.push(dbl(
        "statistical_outlier.stddev_mul",
        s.stddev_mul,
        "outlier above mean + stddev_mul * std of the mean distances",
    ));
    let r = RadiusParams::default();
    specs.push(dbl("radius_outlier.radius", r.radius_m, "search radius, m"));
    specs.push(int(
        "radius_outlier.min_neighbors",
        r.min_neighbors,
        "neighbours needed within the radius (the point itself not counted)",
    ));
    let v = VoxelParams::default();
    specs.push(dbl(
        "voxel_grid.leaf_size",
        v.leaf_size_m,
        "voxel side, m (cells anchored at the origin, as PCL)",
    ));
    specs.push(int(
        "voxel_grid.min_points_per_voxel",
        v.min_points_per_voxel,
        "voxels with fewer points are dropped",
    ));
    let o = OctreeParams::default();
    specs.push(int(
        "octree_reduction.layers",
        o.layers as usize,
        "octree layers n: 2^n cells along the longest side (used when cell_size is 0)",
    ));
    specs.push(dbl(
        "octree_reduction.cell_size",
        0.0,
        "octree cell side, m; the layers follow from the cloud's extent (0: use layers)",
    ));
    let g = GridKnnParams::default();
    specs.push(int(
        "grid_knn_denoise.k",
        g.k,
        "neighbours averaged in each projected plane; fewer in the 9 cells: isolated",
    ));
    specs.push(dbl(
        "grid_knn_denoise.cell_size",
        0.0,
        "raster cell side, m (0: automatic, about k points per cell)",
    ));
    specs.push(dbl(
        "grid_knn_denoise.max_mean_distance",
        0.0,
        "threshold D on the mean distance, m (0: automatic, mean + stddev_mul * std per plane)",
    ));
    specs.push(dbl(
        "grid_knn_denoise.stddev_mul",
        g.stddev_mul,
        "for the automatic D",
    ));
    with_ranges(specs, &RANGES)
}

/// The limits of the filter's numeric parameters (ranges `ros2 param describe` shows).
pub const RANGES: [(&str, ParamRange); 5] = [
    ("statistical_outlier.mean_k", int_range(1, 100_000)),
    ("radius_outlier.radius", double_range(0.0001, 100.0)),
    ("voxel_grid.leaf_size", double_range(0.0001, 100.0)),
    ("octree_reduction.layers", int_range(1, 21)),
    ("grid_knn_denoise.k", int_range(1, 100_000)),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamOverride;

    fn params(overrides: &[(&str, &str)]) -> Result<Params, ParamError> {
        let o: Vec<ParamOverride> = overrides
            .iter()
            .map(|(n, v)| ParamOverride {
                node: None,
                name: n.to_string(),
                value: ParamValue::parse(v).expect("value parses"),
            })
            .collect();
        Params::resolve(&param_specs(), "/barn/filter", "filter", &[], &o)
    }

    fn chain(overrides: &[(&str, &str)]) -> Result<Chain, ParamError> {
        Chain::from_params(&params(overrides).expect("types fit"))
    }

    #[test]
    fn default_chain_is_the_cattle_papers_filter_fusion() {
        let c = chain(&[]).expect("valid");
        assert_eq!(
            c.stages,
            vec![
                Stage::Crop(CropParams::default()),
                Stage::StatisticalOutlier(StatisticalParams {
                    mean_k: 60,
                    stddev_mul: 1.0
                }),
                Stage::VoxelGrid(VoxelParams {
                    leaf_size_m: 0.03,
                    min_points_per_voxel: 0
                }),
            ]
        );
    }

    #[test]
    fn every_stage_reads_its_parameters() {
        let c = chain(&[
            (
                "chain",
                "[radius_outlier, octree_reduction, grid_knn_denoise, voxel_grid]",
            ),
            ("radius_outlier.radius", "0.1"),
            ("radius_outlier.min_neighbors", "3"),
            ("octree_reduction.cell_size", "0.02"),
            ("grid_knn_denoise.k", "5"),
            ("grid_knn_denoise.max_mean_distance", "0.01"),
            ("voxel_grid.leaf_size", "1"),
            ("voxel_grid.min_points_per_voxel", "4"),
        ])
        .expect("valid");
        let names: Vec<&str> = c.stages.iter().map(Stage::name).collect();
        assert_eq!(
            names,
            [
                "radius_outlier",
                "octree_reduction",
                "grid_knn_denoise",
                "voxel_grid"
            ]
        );
        assert_eq!(
            c.stages[0],
            Stage::RadiusOutlier(RadiusParams {
                radius_m: 0.1,
                min_neighbors: 3
            })
        );
        assert_eq!(
            c.stages[1],
            Stage::OctreeReduction(OctreeParams {
                layers: 7,
                cell_size_m: Some(0.02)
            })
        );
        assert_eq!(
            c.stages[2],
            Stage::GridKnnDenoise(GridKnnParams {
                k: 5,
                cell_size_m: None,
                max_mean_distance_m: Some(0.01),
                stddev_mul: 1.0
            })
        );
        assert_eq!(
            c.stages[3],
            Stage::VoxelGrid(VoxelParams {
                leaf_size_m: 1.0,
                min_points_per_voxel: 4
            })
        );
        for name in Stage::NAMES {
            let c = chain(&[("chain", &format!("[{name}]"))]).expect("valid");
            assert_eq!(c.stages[0].name(), *name);
        }
    }

    #[test]
    fn bad_chains_and_values_are_named() {
        let cases: &[(&[(&str, &str)], &str)] = &[
            (&[("chain", "[crop, sharpen]")], "'sharpen'"),
            (&[("crop.min_z", "4.0")], "crop.min_z"),
            (
                &[("statistical_outlier.mean_k", "0")],
                "statistical_outlier.mean_k",
            ),
            (
                &[("statistical_outlier.stddev_mul", ".nan")],
                "statistical_outlier.stddev_mul",
            ),
            (&[("voxel_grid.leaf_size", "-0.1")], "voxel_grid.leaf_size"),
            (
                &[("voxel_grid.min_points_per_voxel", "-1")],
                "voxel_grid.min_points_per_voxel",
            ),
            (
                &[
                    ("chain", "[radius_outlier]"),
                    ("radius_outlier.radius", "0"),
                ],
                "radius_outlier.radius",
            ),
            (
                &[
                    ("chain", "[octree_reduction]"),
                    ("octree_reduction.layers", "22"),
                ],
                "octree_reduction.layers",
            ),
            (
                &[
                    ("chain", "[octree_reduction]"),
                    ("octree_reduction.cell_size", "-1"),
                ],
                "octree_reduction.cell_size",
            ),
            (
                &[("chain", "[grid_knn_denoise]"), ("grid_knn_denoise.k", "0")],
                "grid_knn_denoise.k",
            ),
            (
                &[
                    ("crop.field", "intensity"),
                    ("crop.field_min", "2"),
                    ("crop.field_max", "1"),
                ],
                "crop.field_min",
            ),
            (&[("crop.field", "z")], "crop.field"),
            (
                &[
                    ("chain", "[range_correction]"),
                    ("range_correction.coefficients", "[0.0, -1.15]"),
                ],
                "range_correction.coefficients",
            ),
            (
                &[
                    ("chain", "[range_correction]"),
                    ("range_correction.file", "no_such_range_correction.yaml"),
                ],
                "no_such_range_correction.yaml",
            ),
        ];
        for (overrides, named) in cases {
            let e = chain(overrides).expect_err("invalid");
            assert!(e.to_string().contains(named), "{named}: {e}");
        }
    }

    #[test]
    fn chain_drops_nan_first_and_runs_in_order() {
        let cloud = Cloud::new(vec![[0.0, 0.0, 2.0], [f32::NAN, 0.0, 2.0], [0.0, 0.0, 9.0]]);
        let crop_only = chain(&[("chain", "[crop]")]).expect("valid");
        assert_eq!(
            crop_only.apply(&cloud).expect("runs").points(),
            &[[0.0, 0.0, 2.0]]
        );
        let empty = Chain { stages: vec![] };
        assert_eq!(empty.apply(&cloud).expect("runs").len(), 2);
        // A 2 m voxel grid then the crop differs from the crop then the voxel grid: the
        // centroid of z = 2.8 and 3.4 is 3.1, outside the box.
        let pts = Cloud::new(vec![[0.0, 0.0, 2.8], [0.0, 0.0, 3.4]]);
        let a = chain(&[
            ("chain", "[voxel_grid, crop]"),
            ("voxel_grid.leaf_size", "2"),
        ])
        .expect("valid");
        let b = chain(&[
            ("chain", "[crop, voxel_grid]"),
            ("voxel_grid.leaf_size", "2"),
        ])
        .expect("valid");
        assert!(a.apply(&pts).expect("runs").is_empty());
        assert_eq!(b.apply(&pts).expect("runs").points(), &[[0.0, 0.0, 2.8]]);
    }

    #[test]
    fn organized_frames_keep_their_grid_when_asked() {
        let mut pts: Vec<[f32; 3]> = (0..100)
            .map(|i| [(i % 10) as f32 * 0.01, (i / 10) as f32 * 0.01, 2.0])
            .collect();
        pts[5] = [f32::NAN; 3];
        pts[55] = [0.05, 0.05, 2.8]; // an outlier inside the crop box
        pts[99] = [0.0, 0.0, 9.0]; // outside the crop box
        let frame = Cloud::organized(10, 10, pts).expect("grid");
        let c = chain(&[
            ("chain", "[crop, statistical_outlier]"),
            ("crop.keep_organized", "true"),
            ("statistical_outlier.mean_k", "8"),
            ("statistical_outlier.stddev_mul", "3.0"),
        ])
        .expect("valid");
        let out = c.apply(&frame).expect("runs");
        assert_eq!((out.width(), out.height()), (10, 10));
        let valid = out.finite_indices();
        assert!(!valid.contains(&5) && !valid.contains(&55) && !valid.contains(&99));
        assert_eq!(valid.len(), 97);
        // Without keep_organized the same chain gives the kept points as a list.
        let c = chain(&[
            ("chain", "[crop, statistical_outlier]"),
            ("statistical_outlier.mean_k", "8"),
            ("statistical_outlier.stddev_mul", "3.0"),
        ])
        .expect("valid");
        let out = c.apply(&frame).expect("runs");
        assert_eq!(
            (out.len(), out.height(), out.is_organized()),
            (97, 1, false)
        );
    }

    #[test]
    fn range_correction_runs_first_in_the_optical_frame() {
        // 13 % short: a point truly at z = 1.6 m is reported at 1.392 m, outside the
        // crop (1.5 < z < 3.0) until the correction restores it.
        let cloud = Cloud::new(vec![[0.0, 0.0, 1.6 * 0.87]]);
        let plain = chain(&[("chain", "[crop]")]).expect("valid");
        assert!(plain.apply(&cloud).expect("runs").is_empty());
        let c = chain(&[
            ("chain", "[range_correction, crop]"),
            (
                "range_correction.coefficients",
                &format!("[0.0, {}]", 1.0 / 0.87),
            ),
        ])
        .expect("valid");
        let Stage::RangeCorrection(rc) = &c.stages[0] else {
            panic!("range_correction first");
        };
        assert_eq!(rc.coefficients(), &[0.0, 1.0 / 0.87]);
        let out = c.apply(&cloud).expect("runs");
        assert_eq!(out.len(), 1);
        assert!((out.points()[0][2] - 1.6).abs() < 1e-6);
    }

    #[test]
    fn stage_errors_reach_the_caller() {
        let c =
            chain(&[("chain", "[voxel_grid]"), ("voxel_grid.leaf_size", "1e-5")]).expect("valid");
        let far = Cloud::new(vec![[0.0; 3], [100.0, 0.0, 0.0]]);
        assert!(matches!(
            c.apply(&far),
            Err(FilterError::VoxelGridTooFine { axis: 'x', .. })
        ));
        let c = chain(&[("crop.field", "intensity")]).expect("valid");
        let e = c.apply(&far).expect_err("no such field");
        assert!(e.to_string().contains("'intensity'"), "{e}");
    }
}
