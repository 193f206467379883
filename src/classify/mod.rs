//! The classifier stage: which of the segmenter's clusters is the animal, and of which
//! species, from Viewpoint Feature Histograms matched against a library of known
//! clusters (the cattle paper's method).
//!
//! | step | module | follows | checked by |
//! |---|---|---|---|
//! | VFH signature | [`mod@vfh`] | PCL 1.13 `VFHEstimation` (`VFHSignature308`) | `tests/vfh_pcl.rs`, beside `pcl_normal_estimation` + `pcl_vfh_estimation` |
//! | model library | [`library`] | the paper's labelled signatures; a versioned text file, exact L1 k-nearest (linear or kiddo) | unit tests against brute force; `vfh_library info` |
//! | the decision | [`classifier`] | nearest neighbours within a distance threshold (the paper), plus the cluster's height; a shape test first (upright and thin, too short, flat ...); the candidate with the most animal votes, standing ones first, the nearer on a tie; the species among the nearest animal entries by signature, height and width; then the animal model overrides or vetoes the votes | `vfh_library confusion` on held-out simulated scenes; `tests/vfh_classifier.rs` |
//! | animal model | [`boost`] | gradient-boosted trees (the histogram method) over the cluster's shape, silhouette and VFH; a versioned text file | unit tests (a ring learnt, text round trip, bad files); `vfh_library confusion` with and without it |
//! | the chains' pick | [`pick`] | the accepted cluster, or the largest (bypass) | `accuracy`, `scan` |
//! | labelled scenes | [`scenes`] | the simulator, the filter chain and the segmenter, truth from the scene | the library build and the confusion table |

pub mod boost;
pub mod classifier;
pub mod library;
pub mod pick;
pub mod scenes;
pub mod vfh;

pub use classifier::{
    cluster_model_features, model_feature_names, model_features, signature, Classifier,
    ClassifierParams, ClassifyError, Decision, DEFAULT_LIBRARY, DEFAULT_MODEL,
};
pub use library::{Entry, Library, LibraryError, Neighbour, Scale, ScaleWeights, Search};
pub use vfh::{pair_features, vfh, Vfh, VfhError, VfhParams, VFH_LEN};
