//! Which of the segmenter's clusters the in-process chains (`accuracy`, `scan`) measure:
//! the one the classifier accepts ([`Pick::Classifier`], what the node graph does with
//! `vfh_classifier` between the segmenter and the measurer), or, bypassing it, the
//! largest ([`Pick::Largest`], label 0).
//!
//! The classifier is the shipped default ([`Classifier::new`] with
//! [`ClassifierParams::default`]), loaded once per process; for clouds fused from several
//! views, the same without the animal model ([`fused_classifier`]).

use super::classifier::{Classifier, ClassifierParams, ClassifyError, Decision};
use crate::cloud::Cloud;
use std::sync::OnceLock;

/// How the animal's cluster is picked among the segmenter's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pick {
    /// The cluster the classifier accepts (none: the animal was missed).
    #[default]
    Classifier,
    /// The largest cluster (label 0), without the classifier.
    Largest,
}

impl std::str::FromStr for Pick {
    type Err = String;
    fn from_str(s: &str) -> Result<Pick, String> {
        match s {
            "classifier" => Ok(Pick::Classifier),
            "largest" => Ok(Pick::Largest),
            _ => Err(format!(
                "'{s}' is not a pick: must be classifier or largest"
            )),
        }
    }
}

/// The cluster picked.
#[derive(Clone, Debug, PartialEq)]
pub struct Picked {
    /// Its points (empty when the classifier accepted no cluster).
    pub points: Vec<[f32; 3]>,
    /// The segmenter's label of the cluster (`None`: nothing picked).
    pub label: Option<u32>,
    /// The classifier's decision about it ([`Pick::Classifier`] only).
    pub decision: Option<Decision>,
}

impl Picked {
    /// True when no cluster was picked: the classifier accepted none (the animal was
    /// missed), or there was no cluster.
    pub fn missed(&self) -> bool {
        self.label.is_none()
    }
}

/// The shipped classifier with its default parameters, loaded once.
pub fn default_classifier() -> Result<&'static Classifier, String> {
    static CLASSIFIER: OnceLock<Result<Classifier, String>> = OnceLock::new();
    loaded(&CLASSIFIER, ClassifierParams::default)
}

/// The shipped library with its default parameters but without the animal model, loaded
/// once: for clouds fused from several views (`scan`). The model learnt single camera
/// frames (their silhouette as that camera saw it); a fused cloud seen from one
/// viewpoint is not one, and on the rig's fused animals it preferred a wall.
pub fn fused_classifier() -> Result<&'static Classifier, String> {
    static CLASSIFIER: OnceLock<Result<Classifier, String>> = OnceLock::new();
    loaded(&CLASSIFIER, || ClassifierParams {
        model_file: "none".into(),
        ..ClassifierParams::default()
    })
}

/// The classifier of `cell`, loaded with `params` the first time.
fn loaded(
    cell: &'static OnceLock<Result<Classifier, String>>,
    params: impl FnOnce() -> ClassifierParams,
) -> Result<&'static Classifier, String> {
    cell.get_or_init(|| Classifier::new(params()).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(Clone::clone)
}

/// The points of label `label` in a segmenter output.
pub fn cluster_points(clusters: &Cloud, label: u32) -> Result<Vec<[f32; 3]>, ClassifyError> {
    let labels = clusters
        .field("label")
        .ok_or(ClassifyError::NoLabel)?
        .to_u32_vec();
    Ok(clusters
        .points()
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l == label)
        .map(|(p, _)| *p)
        .collect())
}

/// Picks the animal's cluster of a segmenter output (ground frame, `label` field) seen
/// from `viewpoint` (the camera in that frame), as `pick` says.
pub fn pick_animal(
    clusters: &Cloud,
    viewpoint: [f32; 3],
    pick: Pick,
    classifier: &Classifier,
) -> Result<Picked, ClassifyError> {
    let (label, decision) = match pick {
        Pick::Largest => (Some(0), None),
        Pick::Classifier => {
            let pieces = crate::segment::pieces::PieceParams::default();
            let accepted = classifier
                .classify_with_pieces(clusters, viewpoint, &pieces)?
                .into_iter()
                .find(|d| d.accepted);
            (accepted.as_ref().map(|d| d.label), accepted)
        }
    };
    let points = match label {
        Some(l) => cluster_points(clusters, l)?,
        None => Vec::new(),
    };
    let label = label.filter(|_| !points.is_empty());
    Ok(Picked {
        points,
        label,
        decision,
    })
}

/// The leaf of the voxel grid [`pick_among`] thins clusters with first: the pipeline's
/// (3 cm), as the library's clusters were.
pub const PICK_VOXEL_M: f64 = 0.03;

/// Which of `clusters` (ground frame: z up, ground z = 0; seen from `viewpoint` in that
/// frame) the classifier accepts, each thinned first to [`PICK_VOXEL_M`] voxels as the
/// pipeline's frames are; `None`: it accepts none.
pub fn pick_among(
    clusters: &[Vec<[f32; 3]>],
    viewpoint: [f32; 3],
    classifier: &Classifier,
) -> Result<Option<(usize, Decision)>, ClassifyError> {
    let voxel = crate::filter::VoxelParams {
        leaf_size_m: PICK_VOXEL_M,
        ..crate::filter::VoxelParams::default()
    };
    let mut points = Vec::new();
    let mut labels = Vec::new();
    for (k, c) in clusters.iter().enumerate() {
        // Thinning a finite cloud cannot fail; a cluster that does is left as it is.
        let thin = crate::filter::voxel_grid(&Cloud::new(c.clone()), &voxel)
            .map(|t| t.points().to_vec())
            .unwrap_or_else(|_| c.clone());
        labels.extend(std::iter::repeat_n(k as u32, thin.len()));
        points.extend(thin);
    }
    let mut cloud = Cloud::new(points).with_header("ground", 0);
    cloud
        .add_field(crate::cloud::Field::from_u32("label", &labels))
        .map_err(|_| ClassifyError::NoLabel)?;
    Ok(classifier
        .classify(&cloud, viewpoint)?
        .into_iter()
        .find(|d| d.accepted)
        .map(|d| (d.label as usize, d)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Species, Trunk};
    use crate::classify::scenes::{draw, simulate};

    #[test]
    fn picks_parse_and_the_largest_is_label_zero() {
        assert_eq!("classifier".parse::<Pick>(), Ok(Pick::Classifier));
        assert_eq!("largest".parse::<Pick>(), Ok(Pick::Largest));
        assert!("biggest".parse::<Pick>().is_err());
        let f = simulate(&draw(Species::Cattle, Trunk::Loft, 97_100, 0)).expect("simulates");
        let c = default_classifier().expect("the shipped library loads");
        let largest = pick_animal(&f.clusters, f.viewpoint, Pick::Largest, c).expect("picks");
        assert_eq!(largest.label, Some(0));
        assert_eq!(
            largest.points,
            cluster_points(&f.clusters, 0).expect("labelled")
        );
        let classified =
            pick_animal(&f.clusters, f.viewpoint, Pick::Classifier, c).expect("classifies");
        if let Some(d) = &classified.decision {
            assert!(d.accepted);
            assert_eq!(classified.label, Some(d.label));
            assert_eq!(d.points, classified.points.len());
        } else {
            assert!(classified.missed() && classified.points.is_empty());
        }
        let unlabelled = Cloud::new(vec![[0.0, 0.0, 1.0]; 40]);
        assert!(matches!(
            pick_animal(&unlabelled, f.viewpoint, Pick::Classifier, c),
            Err(ClassifyError::NoLabel)
        ));
    }
}
