//! Gradient-boosted decision trees for one yes/no question (is this cluster the animal?),
//! trained by the logistic loss on binned features, and their text file.
//!
//! # Training
//!
//! The histogram method of LightGBM and scikit-learn's `HistGradientBoostingClassifier`:
//! each feature's values are cut into at most [`BoostParams::bins`] bins at the midpoints
//! between quantiles of its training values; trees grow level by level to
//! [`BoostParams::depth`], each split the one of largest gain
//! `G_l^2 / (H_l + l2) + G_r^2 / (H_r + l2) - G^2 / (H + l2)` (G, H: sums of the logistic
//! loss's gradients and hessians) with at least [`BoostParams::min_leaf`] samples each
//! side; a leaf adds `-G / (H + l2)` times the learning rate to the log-odds. Training is
//! deterministic (ties: the lower feature, then the lower bin). A non-finite feature value
//! counts as [`MISSING`], in training and prediction alike.
//!
//! # File format (`livestock_perception/boosted_trees`, version 1)
//!
//! UTF-8 text, one record a line, `#` starts a comment line:
//!
//! ```text
//! format livestock_perception/boosted_trees
//! version 1
//! features 3
//! feature log_points
//! feature top_m
//! feature vfh_12
//! base -1.2345
//! trees 1
//! tree 3
//! split 1 0.85 1 2
//! leaf 0.0912
//! leaf -0.1133
//! ```
//!
//! `base` is the starting log-odds; `tree N` is followed by its N nodes, the root first:
//! `split F T L R` sends a sample whose feature F (0-based, in the `feature` order) is at
//! most T to node L, else to node R (node numbers within the tree); `leaf V` adds V to the
//! log-odds. The probability is the logistic function of the sum. A reader rejects
//! another format or a newer version, counts that do not match, non-finite numbers, and
//! node references that are out of range or do not point forward (every tree is a tree),
//! naming the line.

use std::fmt::Write as _;
use thiserror::Error;

/// The format name on the first record line.
pub const FORMAT: &str = "livestock_perception/boosted_trees";
/// The version written (and the newest read).
pub const VERSION: u32 = 1;
/// What a non-finite feature value counts as.
pub const MISSING: f32 = -1.0;

/// How the trees are grown.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoostParams {
    /// Number of trees.
    pub trees: usize,
    /// Depth of each tree (levels of splits).
    pub depth: usize,
    /// Shrinkage of each tree's leaves.
    pub learning_rate: f64,
    /// Fewest training samples in a leaf.
    pub min_leaf: usize,
    /// Most bins per feature (at most 256).
    pub bins: usize,
    /// L2 regularisation of the leaf values.
    pub l2: f64,
}

impl Default for BoostParams {
    /// scikit-learn's defaults where they apply (learning rate 0.1, 20 samples a leaf,
    /// 255 bins, no L2), 100 trees of depth 5.
    fn default() -> Self {
        BoostParams {
            trees: 100,
            depth: 5,
            learning_rate: 0.1,
            min_leaf: 20,
            bins: 255,
            l2: 0.0,
        }
    }
}

/// Why training or reading failed.
#[derive(Debug, Error, PartialEq)]
pub enum BoostError {
    /// Nothing to train on.
    #[error("no training samples")]
    Empty,
    /// A sample's length differs from the feature names'.
    #[error("sample {index} has {got} features, the names {want}")]
    Width {
        /// The sample.
        index: usize,
        /// Its length.
        got: usize,
        /// The names' count.
        want: usize,
    },
    /// Only one class among the labels.
    #[error("the training labels are all {0}: both classes are needed")]
    OneClass(bool),
    /// Bad parameters.
    #[error("bad parameters: {0}")]
    Params(String),
    /// A file that is not a model of this format.
    #[error("line {line}: {reason}")]
    Parse {
        /// 1-based line number (0: the end of the file).
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Node {
    Split {
        feature: usize,
        threshold: f32,
        left: usize,
        right: usize,
    },
    Leaf(f64),
}

/// A trained ensemble.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    features: Vec<String>,
    base: f64,
    trees: Vec<Vec<Node>>,
}

fn value(x: f32) -> f32 {
    if x.is_finite() {
        x
    } else {
        MISSING
    }
}

impl Model {
    /// The feature names, in the order a sample gives them.
    pub fn features(&self) -> &[String] {
        &self.features
    }

    /// Number of trees.
    pub fn len(&self) -> usize {
        self.trees.len()
    }

    /// True without any tree.
    pub fn is_empty(&self) -> bool {
        self.trees.is_empty()
    }

    /// The log-odds of a sample (`sample.len()` must equal the feature count; a shorter
    /// one reads its missing features as [`MISSING`]).
    pub fn log_odds(&self, sample: &[f32]) -> f64 {
        let mut sum = self.base;
        for tree in &self.trees {
            let mut i = 0;
            loop {
                match tree[i] {
                    Node::Leaf(v) => {
                        sum += v;
                        break;
                    }
                    Node::Split {
                        feature,
                        threshold,
                        left,
                        right,
                    } => {
                        let x = value(sample.get(feature).copied().unwrap_or(MISSING));
                        i = if x <= threshold { left } else { right };
                    }
                }
            }
        }
        sum
    }

    /// The probability of yes for a sample.
    pub fn probability(&self, sample: &[f32]) -> f64 {
        1.0 / (1.0 + (-self.log_odds(sample)).exp())
    }

    /// Trains on `samples` (one row of `names.len()` values each) and their labels.
    pub fn train(
        names: &[String],
        samples: &[Vec<f32>],
        labels: &[bool],
        params: &BoostParams,
    ) -> Result<Model, BoostError> {
        if samples.is_empty() || samples.len() != labels.len() {
            return Err(BoostError::Empty);
        }
        if let Some((index, s)) = samples
            .iter()
            .enumerate()
            .find(|(_, s)| s.len() != names.len())
        {
            return Err(BoostError::Width {
                index,
                got: s.len(),
                want: names.len(),
            });
        }
        if !(1..=256).contains(&params.bins)
            || params.depth == 0
            || params.min_leaf == 0
            || params.learning_rate.is_nan()
            || params.learning_rate <= 0.0
            || params.l2.is_nan()
            || params.l2 < 0.0
        {
            return Err(BoostError::Params(format!("{params:?}")));
        }
        let positives = labels.iter().filter(|l| **l).count();
        if positives == 0 || positives == labels.len() {
            return Err(BoostError::OneClass(positives > 0));
        }
        let n = samples.len();
        let f = names.len();
        // Thresholds per feature, and each sample's bin (the count of thresholds below it).
        let mut thresholds: Vec<Vec<f32>> = Vec::with_capacity(f);
        let mut binned = vec![0u8; n * f];
        for j in 0..f {
            let mut v: Vec<f32> = samples.iter().map(|s| value(s[j])).collect();
            v.sort_by(f32::total_cmp);
            v.dedup();
            let cuts: Vec<f32> = if v.len() <= params.bins {
                v.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
            } else {
                let mut c: Vec<f32> = (1..params.bins)
                    .map(|b| {
                        let k = b * (v.len() - 1) / params.bins;
                        0.5 * (v[k] + v[k + 1])
                    })
                    .collect();
                c.dedup();
                c
            };
            for (i, s) in samples.iter().enumerate() {
                let x = value(s[j]);
                binned[i * f + j] = cuts.partition_point(|&t| t < x) as u8;
            }
            thresholds.push(cuts);
        }
        let p0 = positives as f64 / n as f64;
        let base = (p0 / (1.0 - p0)).ln();
        let mut score = vec![base; n];
        let mut trees = Vec::with_capacity(params.trees);
        let mut grad = vec![0.0f64; n];
        let mut hess = vec![0.0f64; n];
        for _ in 0..params.trees {
            for i in 0..n {
                let p = 1.0 / (1.0 + (-score[i]).exp());
                grad[i] = p - f64::from(u8::from(labels[i]));
                hess[i] = (p * (1.0 - p)).max(1e-12);
            }
            let mut nodes: Vec<Node> = Vec::new();
            // (node index, its samples) of the level being split.
            let mut level: Vec<(usize, Vec<usize>)> = vec![(0, (0..n).collect())];
            nodes.push(Node::Leaf(0.0));
            for depth in 0..=params.depth {
                let mut next = Vec::new();
                for (at, members) in level {
                    let (g, h) = members
                        .iter()
                        .fold((0.0, 0.0), |(g, h), &i| (g + grad[i], h + hess[i]));
                    let split = if depth < params.depth && members.len() >= 2 * params.min_leaf {
                        best_split(&members, &binned, f, &thresholds, &grad, &hess, params)
                    } else {
                        None
                    };
                    match split {
                        Some((feature, bin)) => {
                            let (l, r): (Vec<usize>, Vec<usize>) = members
                                .iter()
                                .partition(|&&i| usize::from(binned[i * f + feature]) <= bin);
                            let (li, ri) = (nodes.len(), nodes.len() + 1);
                            nodes.push(Node::Leaf(0.0));
                            nodes.push(Node::Leaf(0.0));
                            nodes[at] = Node::Split {
                                feature,
                                threshold: thresholds[feature][bin],
                                left: li,
                                right: ri,
                            };
                            next.push((li, l));
                            next.push((ri, r));
                        }
                        None => {
                            let v = -g / (h + params.l2) * params.learning_rate;
                            nodes[at] = Node::Leaf(v);
                            for &i in &members {
                                score[i] += v;
                            }
                        }
                    }
                }
                if next.is_empty() {
                    break;
                }
                level = next;
            }
            trees.push(nodes);
        }
        Ok(Model {
            features: names.to_vec(),
            base,
            trees,
        })
    }

    /// The model as a file (see the module docs).
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "format {FORMAT}");
        let _ = writeln!(out, "version {VERSION}");
        let _ = writeln!(out, "features {}", self.features.len());
        for name in &self.features {
            let _ = writeln!(out, "feature {name}");
        }
        let _ = writeln!(out, "base {}", self.base);
        let _ = writeln!(out, "trees {}", self.trees.len());
        for tree in &self.trees {
            let _ = writeln!(out, "tree {}", tree.len());
            for node in tree {
                match node {
                    Node::Split {
                        feature,
                        threshold,
                        left,
                        right,
                    } => {
                        let _ = writeln!(out, "split {feature} {threshold} {left} {right}");
                    }
                    Node::Leaf(v) => {
                        let _ = writeln!(out, "leaf {v}");
                    }
                }
            }
        }
        out
    }

    /// Reads a model file (see the module docs).
    pub fn from_text(text: &str) -> Result<Model, BoostError> {
        let records: Vec<(usize, &str)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
            .collect();
        let mut lines = records.into_iter();
        let err = |line: usize, reason: String| BoostError::Parse { line, reason };
        let next = |lines: &mut std::vec::IntoIter<(usize, &str)>,
                    key: &str|
         -> Result<(usize, String), BoostError> {
            let (no, l) = lines
                .next()
                .ok_or_else(|| err(0, format!("the file ends where `{key}` was expected")))?;
            let (k, rest) = l.split_once(' ').unwrap_or((l, ""));
            if k != key {
                return Err(err(no, format!("`{key}` expected, found `{k}`")));
            }
            Ok((no, rest.trim().to_string()))
        };
        let count = |no: usize, s: &str, what: &str| -> Result<usize, BoostError> {
            s.parse()
                .map_err(|_| err(no, format!("{what} `{s}` is not a count")))
        };
        let (no, format) = next(&mut lines, "format")?;
        if format != FORMAT {
            return Err(err(no, format!("format `{format}`, not {FORMAT}")));
        }
        let (no, version) = next(&mut lines, "version")?;
        match version.parse::<u32>() {
            Ok(v) if (1..=VERSION).contains(&v) => {}
            _ => {
                return Err(err(
                    no,
                    format!("version `{version}`: this reader knows 1 to {VERSION}"),
                ))
            }
        }
        let (no, s) = next(&mut lines, "features")?;
        let nf = count(no, &s, "features")?;
        let mut features = Vec::with_capacity(nf);
        for _ in 0..nf {
            let (no, name) = next(&mut lines, "feature")?;
            if name.is_empty() {
                return Err(err(no, "a feature without a name".into()));
            }
            features.push(name);
        }
        let (no, s) = next(&mut lines, "base")?;
        let base: f64 = s
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| err(no, format!("base `{s}` is not a finite number")))?;
        let (no, s) = next(&mut lines, "trees")?;
        let nt = count(no, &s, "trees")?;
        let mut trees = Vec::with_capacity(nt.min(1 << 16));
        for _ in 0..nt {
            let (no, s) = next(&mut lines, "tree")?;
            let nn = count(no, &s, "nodes")?;
            if nn == 0 {
                return Err(err(no, "a tree without nodes".into()));
            }
            let mut nodes = Vec::with_capacity(nn.min(1 << 16));
            for k in 0..nn {
                let (no, l) = lines
                    .next()
                    .ok_or_else(|| err(0, "the file ends inside a tree".into()))?;
                let parts: Vec<&str> = l.split_whitespace().collect();
                let node =
                    match parts.as_slice() {
                        ["leaf", v] => Node::Leaf(
                            v.parse()
                                .ok()
                                .filter(|v: &f64| v.is_finite())
                                .ok_or_else(|| err(no, format!("leaf `{v}` is not finite")))?,
                        ),
                        ["split", f, t, l, r] => {
                            let feature: usize =
                                f.parse().ok().filter(|f| *f < nf).ok_or_else(|| {
                                    err(no, format!("feature `{f}` out of 0..{nf}"))
                                })?;
                            let threshold: f32 =
                                t.parse().ok().filter(|t: &f32| t.is_finite()).ok_or_else(
                                    || err(no, format!("threshold `{t}` is not finite")),
                                )?;
                            let child = |c: &str| -> Result<usize, BoostError> {
                                c.parse().ok().filter(|c| *c > k && *c < nn).ok_or_else(|| {
                                    err(no, format!("child `{c}` is not a later node of {nn}"))
                                })
                            };
                            Node::Split {
                                feature,
                                threshold,
                                left: child(l)?,
                                right: child(r)?,
                            }
                        }
                        _ => {
                            return Err(err(
                                no,
                                format!("`leaf V` or `split F T L R` expected: `{l}`"),
                            ))
                        }
                    };
                nodes.push(node);
            }
            trees.push(nodes);
        }
        if let Some((no, l)) = lines.next() {
            return Err(err(no, format!("more lines after the last tree: `{l}`")));
        }
        Ok(Model {
            features,
            base,
            trees,
        })
    }
}

/// The best (feature, last bin of the left side) of a node's samples, if any split gains.
fn best_split(
    members: &[usize],
    binned: &[u8],
    f: usize,
    thresholds: &[Vec<f32>],
    grad: &[f64],
    hess: &[f64],
    params: &BoostParams,
) -> Option<(usize, usize)> {
    let (mut g_all, mut h_all) = (0.0, 0.0);
    for &i in members {
        g_all += grad[i];
        h_all += hess[i];
    }
    let parent = g_all * g_all / (h_all + params.l2);
    let mut best: Option<(f64, usize, usize)> = None;
    let mut hist = vec![(0.0f64, 0.0f64, 0usize); 256];
    for j in 0..f {
        let cuts = thresholds[j].len();
        if cuts == 0 {
            continue;
        }
        hist[..=cuts].iter_mut().for_each(|b| *b = (0.0, 0.0, 0));
        for &i in members {
            let b = &mut hist[usize::from(binned[i * f + j])];
            b.0 += grad[i];
            b.1 += hess[i];
            b.2 += 1;
        }
        let (mut gl, mut hl, mut nl) = (0.0, 0.0, 0usize);
        for (bin, b) in hist[..cuts].iter().enumerate() {
            gl += b.0;
            hl += b.1;
            nl += b.2;
            let nr = members.len() - nl;
            if nl < params.min_leaf {
                continue;
            }
            if nr < params.min_leaf {
                break;
            }
            let (gr, hr) = (g_all - gl, h_all - hl);
            if hl < 1e-3 || hr < 1e-3 {
                continue;
            }
            let gain = gl * gl / (hl + params.l2) + gr * gr / (hr + params.l2) - parent;
            if gain > 1e-9 && best.is_none_or(|(g, _, _)| gain > g) {
                best = Some((gain, j, bin));
            }
        }
    }
    best.map(|(_, j, bin)| (j, bin))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("x{i}")).collect()
    }

    /// Points in the unit square, labelled by a ring (not linearly separable) plus a
    /// feature of noise.
    fn ring(n: usize, seed: u64) -> (Vec<Vec<f32>>, Vec<bool>) {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut x = Vec::new();
        let mut y = Vec::new();
        for _ in 0..n {
            let (a, b, c) = (next(), next(), next());
            let r = ((a - 0.5).powi(2) + (b - 0.5).powi(2)).sqrt();
            x.push(vec![a, b, c]);
            y.push((0.2..0.4).contains(&r));
        }
        (x, y)
    }

    #[test]
    fn learns_a_ring_and_generalises() {
        let (x, y) = ring(3000, 1);
        let m = Model::train(&names(3), &x, &y, &BoostParams::default()).expect("works");
        let (xt, yt) = ring(2000, 2);
        let right = xt
            .iter()
            .zip(&yt)
            .filter(|(s, l)| (m.probability(s) >= 0.5) == **l)
            .count();
        // A constant answer gets about 62 % (the ring's share is 38 %).
        assert!(right as f64 / 2000.0 > 0.93, "{right} of 2000 right");
    }

    #[test]
    fn text_round_trip_predicts_the_same() {
        let (x, y) = ring(500, 3);
        let p = BoostParams {
            trees: 7,
            ..BoostParams::default()
        };
        let m = Model::train(&names(3), &x, &y, &p).expect("works");
        let back = Model::from_text(&m.to_text()).expect("works");
        assert_eq!(back.len(), 7);
        for s in &x {
            assert_eq!(m.probability(s), back.probability(s));
        }
        // Non-finite values read as MISSING in both.
        let nan = [f32::NAN, 0.5, f32::INFINITY];
        assert_eq!(m.log_odds(&nan), m.log_odds(&[MISSING, 0.5, MISSING]));
        // Training is deterministic.
        assert_eq!(m, Model::train(&names(3), &x, &y, &p).expect("works"));
    }

    #[test]
    fn bad_inputs_are_named() {
        let n = names(2);
        assert_eq!(
            Model::train(&n, &[vec![0.0, 1.0]], &[true], &BoostParams::default()),
            Err(BoostError::OneClass(true))
        );
        assert_eq!(
            Model::train(&n, &[vec![0.0]], &[true], &BoostParams::default()),
            Err(BoostError::Width {
                index: 0,
                got: 1,
                want: 2
            })
        );
        let good = "format livestock_perception/boosted_trees\nversion 1\nfeatures 1\nfeature a\nbase 0\ntrees 1\ntree 3\nsplit 0 0.5 1 2\nleaf 1\nleaf -1\n";
        let m = Model::from_text(good).expect("works");
        assert!(m.probability(&[0.0]) > 0.7 && m.probability(&[1.0]) < 0.3);
        for (bad, needle) in [
            (good.replace("version 1", "version 9"), "version"),
            (
                good.replace("split 0 0.5 1 2", "split 0 0.5 0 2"),
                "later node",
            ),
            (good.replace("split 0 0.5 1 2", "split 3 0.5 1 2"), "out of"),
            (good.replace("leaf 1\n", "leaf NaN\n"), "not finite"),
            (good.replace("tree 3", "tree 4"), "ends inside"),
            (good.replace("trees 1", "trees 0"), "more lines"),
            (good.replace("boosted_trees", "other"), "format"),
        ] {
            let e = Model::from_text(&bad).expect_err("refused").to_string();
            assert!(e.contains(needle), "{e}");
        }
    }
}
