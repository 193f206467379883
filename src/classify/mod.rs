//! The classifier stage: which of the segmenter's clusters is the animal, and of which
//! species, from Viewpoint Feature Histograms matched against a library of known
//! clusters (the cattle paper's method).
//!
//! | step | module | follows | checked by |
//! |---|---|---|---|
//! | VFH signature | [`vfh`] | PCL 1.13 `VFHEstimation` (`VFHSignature308`) | `tests/vfh_pcl.rs`, beside `pcl_normal_estimation` + `pcl_vfh_estimation` |

pub mod classifier;
pub mod library;
pub mod scenes;
pub mod vfh;

pub use classifier::{
    signature, Classifier, ClassifierParams, ClassifyError, Decision, DEFAULT_LIBRARY,
};
pub use library::{Entry, Library, LibraryError, Neighbour, Search};
pub use vfh::{pair_features, vfh, Vfh, VfhError, VfhParams, VFH_LEN};
