//! `vfh_library`: VFH signatures of clouds, the model library the classifier matches
//! against (build it, describe it), and the classifier's evaluation on held-out simulated
//! scenes (see `livestock_perception::classify`).

use anyhow::{bail, Context, Result};
use livestock_perception::bag::BagReader;
use livestock_perception::camera::loft::dairy_cow_dims;
use livestock_perception::camera::mesh_animal::MeshAnimal;
use livestock_perception::camera::{Species, Trunk};
use livestock_perception::classify::boost::{BoostParams, Model};
use livestock_perception::classify::classifier::{ranking_signature, shape_features, silhouette};
use livestock_perception::classify::library::ANIMAL;
use livestock_perception::classify::scenes::{draw, draw_mesh, simulate, visible_share, SceneDraw};
use livestock_perception::classify::{cluster_model_features, model_feature_names};
use livestock_perception::classify::{
    signature, vfh, Classifier, ClassifierParams, Entry, Library, Search, Vfh, VfhParams,
};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::read_cloud;
use livestock_perception::msg::{PointCloud2, RosMessage};
use livestock_perception::normals::normals_from_fields;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// The normal-estimation radius of libraries built here unless `--normal-radius` says.
const NORMAL_RADIUS_M: f64 = 0.05;
/// The brackets of the animal's visible share in `confusion` (lower bound, name), from
/// the top.
const SHARE_BRACKETS: [(f64, &str); 3] = [
    (0.9, "whole (90 % or more)"),
    (0.5, "partly hidden (50-90 %)"),
    (0.0, "mostly hidden (under 50 %)"),
];

/// First seed of the held-out scenes (`confusion`); the shipped library uses seeds below.
const HELD_OUT_SEED: u64 = 90_000;
/// The mesh animal of the held-out scenes unless `--mesh` says (relative to the
/// repository root).
/// Frames whose animal cluster has fewer points are reported apart as hardly visible.
const HARDLY_VISIBLE: usize = 300;
const DEFAULT_MESH: &str = "tests/data/animals/dairy_cow.ply";

const USAGE: &str = "\
usage:
  vfh_library build -o LIB [--model MODEL [--model-trees T] [--model-depth D]]
                    [--sim [--scenes N] [--model-scenes M] [--seed S]] [--normal-radius R]
                    [--viewpoint x,y,z] [SPECIES/CLASS=PATH ...]
  vfh_library info LIB
  vfh_library signature CLOUD [--viewpoint x,y,z] [--normal-radius R]
  vfh_library confusion [--library LIB] [--model MODEL|none] [--model-min P]
                        [--model-ratio R] [--model-reject P] [--scenes N] [--seed S]
                        [--search linear|kdtree]
                        [--max-distance D] [--size-weight W] [--sample-points N]
                        [--mesh FILE|none] [--mesh-scenes M] [--min-votes N]
                        [--standing-bonus N] [--solid-fill F] [--behind-m M]
                        [--front-ratio R]
  vfh_library dump -o FILE.tsv [--scenes N] [--mesh-scenes M] [--seed S] [--mesh FILE|none]
                   [--neighbours K] [--library LIB] [--model MODEL|none]
  vfh_library bench [--library LIB] [--queries N]

build     makes a library file (format: livestock_perception/vfh_library version 2, see
          the classify::library docs). --sim: simulated cluttered barn scenes, N per
          species and trunk family (default 100) from seed S (default 1): every cluster
          labelled by the simulator (animal, wall, gate, stall_bar, person, bale,
          feed_bin, occluded_animal, floor). SPECIES/CLASS=PATH: labelled clusters from
          files: a cloud file (PCD, PLY, text; z up, ground z = 0, as the segmenter's
          ground frame) is one cluster; a bag (.mcap) gives one
          cluster per PointCloud2 message (with a `label` field: the points of label 0).
          SPECIES is cattle, sheep or - (not an animal); CLASS is animal or what the
          cluster is. Clusters from files are seen from --viewpoint (default 0,0,0: the
          origin of their frame, as PCL assumes).
          --model MODEL: also trains the animal model (boosted trees, format
          livestock_perception/boosted_trees version 1, see the classify::boost docs)
          on the same clusters, animal against everything else, and writes it to MODEL
          (T trees of depth D, default 100 and 5). --model-scenes M: the model learns
          the clusters of the first M simulated scenes (default N), the library keeps
          the first N. The shipped library and model: vfh_library build --sim
          -o models/vfh_library.txt --model models/vfh_model.txt --model-scenes 600
info      format, version, normal radius, entries by class and species.
signature prints the 308 values of a cloud's VFH (PCL's VFHSignature308, PCL's
          defaults), with the normals in its normal_x/normal_y/normal_z fields as PCL
          writes them, or estimated first (radius R, default 0.05 m) towards the
          viewpoint (default 0,0,0, as pcl_normal_estimation).
confusion runs the classifier on held-out simulated scenes (seeds from 90000 unless
          --seed; never used for the shipped library), N per species and trunk (default
          100) plus M (default N) cattle scenes with the mesh animal FILE (default
          tests/data/animals/dairy_cow.ply, from the repository root; never in the
          library; a seed the library's simulated entries were made from is refused),
          and prints the confusion table (true class x decision), the frame
          rates (animal accepted with every other cluster rejected; and species right),
          the frames whose animal is hardly visible (not segmented, or under 300
          points) apart, each animal family, the frames by how much of the animal the
          clutter leaves in view (classify::scenes::visible_share: whole, partly or
          mostly hidden), the same frames without the animal (its
          cluster and the pieces split off it removed: what is accepted there, a
          false alarm), the time per frame, and every failed frame with each
          cluster's decision (votes, candidate, standing, range).
dump      writes every cluster of such scenes as a TSV line: scene, truth (class, purity,
          species), points, range, camera height, shape features, the classifier's
          verdict, the K nearest library entries (class/species/distance/top) of the
          ranking signature and of the exact one (K = 0, the default: none), the
          animal votes and candidacy, the silhouette (occupied 5 cm bins across the
          line of sight per tenth of the height, those of the low and the trunk
          range, bearing interval, nearest range), VFH (for study).
bench     times the exact nearest-neighbour search of a library: linear scan against the
          kiddo k-d tree, on the library's own signatures as queries.
";

fn parse_vec3(flag: &str, text: &str) -> Result<[f32; 3]> {
    let v: Vec<f32> = text
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{flag} {text}: not three comma-separated numbers"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => bail!("{flag} {text}: three finite numbers x,y,z are needed"),
    }
}

/// `--flag value` pairs and positional arguments.
struct Args {
    flags: BTreeMap<String, String>,
    switches: Vec<String>,
    positional: Vec<String>,
}

fn parse(args: &[String], with_value: &[&str], switches: &[&str]) -> Result<Args> {
    let mut out = Args {
        flags: BTreeMap::new(),
        switches: Vec::new(),
        positional: Vec::new(),
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if with_value.contains(&a.as_str()) {
            let v = it.next().with_context(|| format!("{a} needs a value"))?;
            out.flags.insert(a.clone(), v.clone());
        } else if switches.contains(&a.as_str()) {
            out.switches.push(a.clone());
        } else if a.starts_with("--")
            || (a.starts_with('-') && a.chars().nth(1).is_some_and(|c| c.is_ascii_alphabetic()))
        {
            bail!("unknown option {a}\n\n{USAGE}");
        } else {
            out.positional.push(a.clone());
        }
    }
    Ok(out)
}

impl Args {
    fn number<T: std::str::FromStr>(&self, flag: &str, default: T) -> Result<T> {
        match self.flags.get(flag) {
            None => Ok(default),
            Some(v) => v
                .parse()
                .map_err(|_| anyhow::anyhow!("{flag} {v}: not a valid number")),
        }
    }
}

fn normal_radius(a: &Args) -> Result<f64> {
    let r: f64 = a.number("--normal-radius", NORMAL_RADIUS_M)?;
    if !(r.is_finite() && r > 0.0) {
        bail!("--normal-radius must be > 0, got {r}");
    }
    Ok(r)
}

fn signature_cmd(args: &[String]) -> Result<()> {
    let a = parse(args, &["--viewpoint", "--normal-radius"], &[])?;
    let [path] = a.positional.as_slice() else {
        bail!("signature needs one CLOUD\n\n{USAGE}");
    };
    let viewpoint = match a.flags.get("--viewpoint") {
        Some(v) => parse_vec3("--viewpoint", v)?,
        None => [0.0; 3],
    };
    let cloud = read_cloud(Path::new(path)).with_context(|| format!("reading {path}"))?;
    let h = match normals_from_fields(&cloud) {
        Some(normals) => {
            let n: Vec<[f32; 3]> = normals.iter().map(|n| n.normal).collect();
            vfh(
                cloud.points(),
                &n,
                &VfhParams {
                    viewpoint,
                    ..VfhParams::default()
                },
            )?
        }
        None => signature(cloud.points(), normal_radius(&a)?, viewpoint)?,
    };
    let text: Vec<String> = h.0.iter().map(|v| format!("{v}")).collect();
    println!("{}", text.join(" "));
    Ok(())
}

fn species_name(s: Species) -> &'static str {
    match s {
        Species::Cattle => "cattle",
        Species::Sheep => "sheep",
    }
}

/// Labelled simulated clusters of scenes per species and trunk from `seed`: the library
/// entries of the first `scenes`, and the animal model's training samples (features, is
/// the animal) of the clusters of the first `model_scenes`.
/// `sample_points`: the classifier's, whose ranking signatures the model is fed.
fn sim_entries(
    scenes: u64,
    model_scenes: u64,
    seed: u64,
    radius: f64,
    sample_points: usize,
) -> Result<(Vec<Entry>, Vec<Sample>)> {
    let mut entries = Vec::new();
    let mut samples = Vec::new();
    for species in [Species::Cattle, Species::Sheep] {
        for trunk in Trunk::ALL {
            for index in 0..scenes.max(model_scenes) {
                let d = draw(species, trunk, seed, index);
                let frame = match simulate(&d) {
                    Ok(f) => f,
                    Err(e) => {
                        eprintln!(
                            "scene {} {} {index}: skipped: {e}",
                            species_name(species),
                            trunk.name()
                        );
                        continue;
                    }
                };
                let labels = frame
                    .clusters
                    .field("label")
                    .context("label field")?
                    .to_u32_vec();
                for t in &frame.truth {
                    if t.purity < 0.8 || t.len < 30 {
                        continue;
                    }
                    let points: Vec<[f32; 3]> = frame
                        .clusters
                        .points()
                        .iter()
                        .zip(&labels)
                        .filter(|(_, l)| **l == t.label)
                        .map(|(p, _)| *p)
                        .collect();
                    let Ok(sig) = signature(&points, radius, frame.viewpoint) else {
                        continue;
                    };
                    let shape = shape_features(&points);
                    if index < model_scenes {
                        samples.push((
                            cluster_model_features(
                                &points,
                                frame.viewpoint,
                                radius,
                                sample_points,
                                &shape,
                                &sig,
                            )?,
                            t.class == ANIMAL,
                        ));
                    }
                    if index >= scenes {
                        continue;
                    }
                    entries.push(Entry {
                        species: t.species.map(|s| species_name(s).to_string()),
                        class: t.class.to_string(),
                        scale: shape.scale(),
                        source: format!(
                            "sim:seed={seed},scene={index},trunk={},build={},points={}",
                            trunk.name(),
                            d.case.build,
                            t.len
                        ),
                        view: d.view(),
                        signature: sig,
                    });
                }
            }
        }
    }
    Ok((entries, samples))
}

/// One training sample of the animal model: its features and whether it is the animal.
type Sample = (Vec<f32>, bool);

/// Trains the animal model on `samples` and writes it to `out`.
fn write_model(out: &str, samples: &[Sample], params: &BoostParams) -> Result<()> {
    let t0 = Instant::now();
    let (x, y): (Vec<Vec<f32>>, Vec<bool>) = samples.iter().cloned().unzip();
    let model = Model::train(&model_feature_names(), &x, &y, params)
        .with_context(|| format!("training the animal model for {out}"))?;
    std::fs::write(out, model.to_text()).with_context(|| format!("writing {out}"))?;
    println!(
        "model {out}: {} trees of depth {} over {} features, trained on {} clusters ({} animals) in {:.1} s",
        model.len(),
        params.depth,
        model.features().len(),
        x.len(),
        y.iter().filter(|a| **a).count(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The clusters of one `SPECIES/CLASS=PATH` input.
fn file_clusters(path: &Path) -> Result<Vec<Vec<[f32; 3]>>> {
    let of = |c: &Cloud| -> Vec<[f32; 3]> {
        match c.field("label") {
            Some(l) => c
                .points()
                .iter()
                .zip(l.to_u32_vec())
                .filter(|(_, l)| *l == 0)
                .map(|(p, _)| *p)
                .collect(),
            None => c.points().to_vec(),
        }
    };
    if path.extension().is_some_and(|e| e == "mcap") {
        let mut out = Vec::new();
        for m in BagReader::open(path).with_context(|| format!("opening {}", path.display()))? {
            let m = m.with_context(|| format!("reading {}", path.display()))?;
            if m.type_name() == PointCloud2::TYPE_NAME {
                out.push(of(&m.decode_cloud()?));
            }
        }
        if out.is_empty() {
            bail!("{}: no PointCloud2 messages", path.display());
        }
        Ok(out)
    } else {
        Ok(vec![of(
            &read_cloud(path).with_context(|| format!("reading {}", path.display()))?
        )])
    }
}

fn build_cmd(args: &[String]) -> Result<()> {
    let a = parse(
        args,
        &[
            "-o",
            "--model",
            "--model-scenes",
            "--model-trees",
            "--model-depth",
            "--scenes",
            "--seed",
            "--normal-radius",
            "--viewpoint",
        ],
        &["--sim"],
    )?;
    let out = a.flags.get("-o").context("build needs -o LIB")?;
    let radius = normal_radius(&a)?;
    let viewpoint = match a.flags.get("--viewpoint") {
        Some(v) => parse_vec3("--viewpoint", v)?,
        None => [0.0; 3],
    };
    let mut entries = Vec::new();
    let mut samples = Vec::new();
    let sample_points = ClassifierParams::default().sample_points;
    if a.switches.iter().any(|s| s == "--sim") {
        let scenes: u64 = a.number("--scenes", 100)?;
        let seed: u64 = a.number("--seed", 1)?;
        if seed >= HELD_OUT_SEED {
            bail!("--seed {seed}: seeds from {HELD_OUT_SEED} are held out for `confusion`");
        }
        let t0 = Instant::now();
        let model_scenes: u64 = a.number("--model-scenes", scenes)?;
        let (e, s) = sim_entries(scenes, model_scenes, seed, radius, sample_points)?;
        entries.extend(e);
        samples.extend(s);
        eprintln!(
            "simulated {} clusters in {:.1} s",
            entries.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    for input in &a.positional {
        let (label, path) = input
            .split_once('=')
            .with_context(|| format!("`{input}` is not SPECIES/CLASS=PATH"))?;
        let (species, class) = label
            .split_once('/')
            .with_context(|| format!("`{label}` is not SPECIES/CLASS"))?;
        if !matches!(species, "cattle" | "sheep" | "-") {
            bail!("`{input}`: species must be cattle, sheep or -");
        }
        if class == ANIMAL && species == "-" {
            bail!("`{input}`: an animal needs a species");
        }
        for (k, points) in file_clusters(Path::new(path))?.iter().enumerate() {
            let sig = signature(points, radius, viewpoint)
                .with_context(|| format!("{path}: cluster {k}"))?;
            let shape = shape_features(points);
            samples.push((
                cluster_model_features(points, viewpoint, radius, sample_points, &shape, &sig)?,
                class == ANIMAL,
            ));
            entries.push(Entry {
                species: (species != "-").then(|| species.to_string()),
                class: class.to_string(),
                scale: shape.scale(),
                source: format!("file:{path}#{k}"),
                view: format!(
                    "viewpoint={},{},{}",
                    viewpoint[0], viewpoint[1], viewpoint[2]
                ),
                signature: sig,
            });
        }
    }
    if entries.is_empty() {
        bail!("nothing to build from: give --sim or SPECIES/CLASS=PATH inputs");
    }
    let lib = Library::new(radius, entries)?;
    std::fs::write(out, lib.to_text()).with_context(|| format!("writing {out}"))?;
    print_info(&lib, out);
    if let Some(model) = a.flags.get("--model") {
        let defaults = BoostParams::default();
        let params = BoostParams {
            trees: a.number("--model-trees", defaults.trees)?,
            depth: a.number("--model-depth", defaults.depth)?,
            ..defaults
        };
        write_model(model, &samples, &params)?;
    }
    Ok(())
}

fn print_info(lib: &Library, path: &str) {
    let mut counts: BTreeMap<(String, String), usize> = BTreeMap::new();
    for e in lib.entries() {
        *counts
            .entry((
                e.class.clone(),
                e.species.clone().unwrap_or_else(|| "-".into()),
            ))
            .or_default() += 1;
    }
    println!("library {path}");
    println!(
        "format livestock_perception/vfh_library version {}, 308 bins",
        lib.version()
    );
    let names = ["top_m", "bottom_m", "length_m", "width_m"];
    let present: Vec<&str> = names
        .iter()
        .zip(lib.scale_present())
        .filter(|(_, p)| *p)
        .map(|(n, _)| *n)
        .collect();
    println!("scale columns: {}", present.join(", "));
    println!(
        "normal radius {} m, viewpoint: the camera",
        lib.normal_radius_m
    );
    println!("entries {}", lib.len());
    for ((class, species), n) in counts {
        println!("  {class:<16} {species:<7} {n}");
    }
}

fn info_cmd(args: &[String]) -> Result<()> {
    let [path] = args else {
        bail!("info needs one LIB\n\n{USAGE}");
    };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let lib = Library::from_text(&text).with_context(|| path.clone())?;
    print_info(&lib, path);
    Ok(())
}

fn classifier(a: &Args) -> Result<Classifier> {
    let mut params = ClassifierParams::default();
    if let Some(l) = a.flags.get("--library") {
        params.library_file = l.clone();
    }
    if let Some(m) = a.flags.get("--model") {
        params.model_file = m.clone();
    }
    if let Some(s) = a.flags.get("--search") {
        params.search = s.parse::<Search>().map_err(anyhow::Error::msg)?;
    }
    if let Some(d) = a.flags.get("--max-distance") {
        params.max_distance = d.parse().context("--max-distance: not a number")?;
    }
    if let Some(n) = a.flags.get("--sample-points") {
        params.sample_points = n.parse().context("--sample-points: not a count")?;
    }
    if let Some(w) = a.flags.get("--size-weight") {
        params.size_weight = w.parse().context("--size-weight: not a number")?;
    }
    if let Some(n) = a.flags.get("--min-votes") {
        params.min_votes = n.parse().context("--min-votes: not a count")?;
        if params.min_votes == 0 || params.min_votes > params.k {
            bail!("--min-votes {n}: must be in 1..={}", params.k);
        }
    }
    if let Some(n) = a.flags.get("--standing-bonus") {
        params.standing_bonus = n.parse().context("--standing-bonus: not a count")?;
    }
    for (flag, value) in [
        ("--solid-fill", &mut params.solid_fill),
        ("--behind-m", &mut params.behind_m),
        ("--model-min", &mut params.model_min),
        ("--model-ratio", &mut params.model_ratio),
        ("--model-reject", &mut params.model_reject),
        ("--front-ratio", &mut params.front_ratio),
    ] {
        if let Some(v) = a.flags.get(flag) {
            let v: f64 = v.parse().with_context(|| format!("{flag}: not a number"))?;
            if !(v.is_finite() && v >= 0.0) {
                bail!("{flag} {v}: must be >= 0 (0: off)");
            }
            *value = v;
        }
    }
    Ok(Classifier::new(params)?)
}

fn confusion_cmd(args: &[String]) -> Result<()> {
    let a = parse(
        args,
        &[
            "--library",
            "--model",
            "--model-min",
            "--model-ratio",
            "--model-reject",
            "--scenes",
            "--seed",
            "--search",
            "--max-distance",
            "--size-weight",
            "--mesh",
            "--mesh-scenes",
            "--sample-points",
            "--min-votes",
            "--standing-bonus",
            "--solid-fill",
            "--behind-m",
            "--front-ratio",
        ],
        &[],
    )?;
    let c = classifier(&a)?;
    let scenes: u64 = a.number("--scenes", 100)?;
    let seed: u64 = a.number("--seed", HELD_OUT_SEED)?;
    // Held out means no scene of the library: its simulated entries name their seeds.
    let library_seeds = sim_seeds(c.library());
    if library_seeds.contains(&seed) {
        bail!("--seed {seed}: the library was built from scenes of this seed; held-out scenes need another");
    }
    // true class -> decision -> count
    let mut table: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    let (mut frames, mut frames_ok, mut species_ok, mut with_animal) =
        (0usize, 0usize, 0usize, 0usize);
    let mut times = Vec::new();
    let mut failures = Vec::new();
    let mesh = mesh_of(&a)?;
    // As the node joins them (its `pieces.*` defaults).
    let pieces = livestock_perception::segment::pieces::PieceParams::default();
    let mesh_scenes: u64 = a.number("--mesh-scenes", scenes)?;
    // Frames whose animal is hardly visible: not segmented as a cluster of its own, or
    // its cluster under HARDLY_VISIBLE points. Counted in every rate, and also shown
    // apart.
    let (mut hard, mut hard_ok) = (0usize, 0usize);
    let mut per_family: BTreeMap<String, (usize, usize, usize)> = BTreeMap::new();
    // Frames without the animal: what the classifier made of the rest.
    let mut without: BTreeMap<String, usize> = BTreeMap::new();
    // Frames by how much of the animal the clutter leaves in view: (frames, right,
    // species right) per share bracket.
    let mut by_share = [(0usize, 0usize, 0usize); SHARE_BRACKETS.len()];
    for spec in scene_specs(scenes, mesh_scenes, mesh.as_ref()) {
        let (species, index) = (spec.species, spec.index);
        {
            {
                let d = draw_spec(&spec, seed, mesh.as_ref());
                let Ok(frame) = simulate(&d) else { continue };
                let t0 = Instant::now();
                let decisions =
                    c.classify_with_pieces(&frame.clusters, frame.viewpoint, &pieces)?;
                times.push(t0.elapsed().as_secs_f64() * 1e3);
                frames += 1;
                let mut ok = true;
                let mut has_animal = false;
                let mut sp_ok = true;
                for dec in &decisions {
                    let truth = &frame.truth[dec.label as usize];
                    let class = if truth.purity < 0.5 {
                        "mixed"
                    } else {
                        truth.class
                    };
                    let is_animal = class == "animal";
                    has_animal |= is_animal;
                    let verdict = if dec.accepted {
                        format!("accepted {}", dec.species.as_deref().unwrap_or("-"))
                    } else {
                        "rejected".to_string()
                    };
                    *table
                        .entry(class.to_string())
                        .or_default()
                        .entry(verdict)
                        .or_default() += 1;
                    if dec.accepted != is_animal {
                        ok = false;
                    }
                    if dec.accepted
                        && is_animal
                        && dec.species.as_deref() != Some(species_name(species))
                    {
                        sp_ok = false;
                    }
                }
                if !has_animal {
                    // the animal was not segmented as one cluster of its own: a failure
                    // of the frame, counted against us
                    ok = false;
                    *table
                        .entry("animal".into())
                        .or_default()
                        .entry("not segmented".into())
                        .or_default() += 1;
                }
                with_animal += usize::from(has_animal);
                // The same frame without the animal (its cluster and the pieces split
                // off it): any cluster accepted there is a false alarm (a second animal,
                // then the only one, counted apart).
                let labels = frame
                    .clusters
                    .field("label")
                    .context("label field")?
                    .to_u32_vec();
                let keep: Vec<usize> = (0..labels.len())
                    .filter(|&i| {
                        let t = &frame.truth[labels[i] as usize];
                        !(t.purity >= 0.5 && matches!(t.class, "animal" | "animal_part"))
                    })
                    .collect();
                let row = if keep.is_empty() {
                    "no cluster left".to_string()
                } else {
                    let rest = frame.clusters.select(&keep);
                    match c
                        .classify_with_pieces(&rest, frame.viewpoint, &pieces)?
                        .iter()
                        .find(|d| d.accepted)
                    {
                        None => "nothing accepted".to_string(),
                        Some(d) => {
                            let t = &frame.truth[d.label as usize];
                            format!(
                                "accepted {}",
                                if t.purity < 0.5 { "mixed" } else { t.class }
                            )
                        }
                    }
                };
                *without.entry(row).or_default() += 1;
                let animal_points = frame
                    .truth
                    .iter()
                    .filter(|t| t.class == "animal" && t.purity >= 0.5)
                    .map(|t| t.len)
                    .max()
                    .unwrap_or(0);
                if animal_points < HARDLY_VISIBLE {
                    hard += 1;
                    hard_ok += usize::from(ok && sp_ok);
                }
                let share = visible_share(&d);
                let bracket = SHARE_BRACKETS
                    .iter()
                    .position(|(lo, _)| share >= *lo)
                    .unwrap_or(SHARE_BRACKETS.len() - 1);
                let b = &mut by_share[bracket];
                b.0 += 1;
                b.1 += usize::from(ok);
                b.2 += usize::from(ok && sp_ok);
                let fam = per_family.entry(spec.family.clone()).or_default();
                fam.0 += 1;
                fam.1 += usize::from(ok);
                fam.2 += usize::from(ok && sp_ok);
                frames_ok += usize::from(ok);
                species_ok += usize::from(ok && sp_ok);
                if !ok || !sp_ok {
                    failures.push(format!(
                        "{} {} scene {index}: {}",
                        species_name(species),
                        spec.family,
                        decisions
                            .iter()
                            .map(|dec| format!(
                                "[{} {} pts: {} -> {} {:.1} votes {}{}{}{}{} fill {:.2} p {:.3} at {:.1} m{}]",
                                frame.truth[dec.label as usize].class,
                                dec.points,
                                dec.class.as_deref().unwrap_or("none"),
                                dec.species.as_deref().unwrap_or("-"),
                                dec.distance,
                                dec.animal_votes,
                                if dec.candidate { " candidate" } else { "" },
                                if dec.standing { " standing" } else { "" },
                                if dec.solid { " solid" } else { "" },
                                if dec.behind { " behind" } else { "" },
                                dec.low_fill,
                                dec.animal_probability,
                                dec.range_m,
                                match (dec.accepted, dec.with_pieces) {
                                    (true, true) => " ACCEPTED with its pieces",
                                    (true, false) => " ACCEPTED",
                                    _ => "",
                                }
                            ))
                            .collect::<Vec<_>>()
                            .join(" ")
                    ));
                }
            }
        }
    }
    let verdicts: Vec<String> = {
        let mut v: Vec<String> = table.values().flat_map(|m| m.keys().cloned()).collect();
        v.sort();
        v.dedup();
        v
    };
    println!(
        "held-out scenes: seed {seed}, {scenes} per species and trunk family, library {} ({} entries, simulated from seed(s) {:?}: no overlap), max_distance {}, animal model {}",
        if c.params.library_file.is_empty() { "shipped" } else { &c.params.library_file },
        c.library().len(),
        library_seeds,
        c.params.max_distance,
        match (c.model(), c.params.model_file.as_str()) {
            (None, _) => "none".to_string(),
            (Some(m), file) => format!(
                "{} ({} trees; min {}, ratio {}, reject {})",
                if file.is_empty() { "shipped" } else { file },
                m.len(),
                c.params.model_min,
                c.params.model_ratio,
                c.params.model_reject
            ),
        }
    );
    print!("| true class |");
    for v in &verdicts {
        print!(" {v} |");
    }
    println!();
    print!("|---|");
    for _ in &verdicts {
        print!("---|");
    }
    println!();
    for (class, row) in &table {
        print!("| {class} |");
        for v in &verdicts {
            print!(" {} |", row.get(v).copied().unwrap_or(0));
        }
        println!();
    }
    let pct = |n: usize| 100.0 * n as f64 / frames.max(1) as f64;
    println!("frames {frames} (animal segmented as its own cluster in {with_animal})");
    println!(
        "animal accepted and every other cluster rejected: {frames_ok} ({:.1} %)",
        pct(frames_ok)
    );
    println!(
        "... and species right: {species_ok} ({:.1} %)",
        pct(species_ok)
    );
    println!(
        "hardly visible animal (not segmented, or under {HARDLY_VISIBLE} points): {hard} frames, {hard_ok} of them right; the other {}: {} right ({:.1} %)",
        frames - hard,
        species_ok - hard_ok,
        100.0 * (species_ok - hard_ok) as f64 / (frames - hard).max(1) as f64
    );
    for (fam, (n, ok, sp)) in &per_family {
        println!(
            "  {fam}: {n} frames, accepted right {ok} ({:.1} %), species right {sp} ({:.1} %)",
            100.0 * *ok as f64 / (*n).max(1) as f64,
            100.0 * *sp as f64 / (*n).max(1) as f64
        );
    }
    println!("| the animal in view (its pixels against the view without clutter) | frames | right | species right |");
    println!("|---|---|---|---|");
    for ((_, name), (n, ok, sp)) in SHARE_BRACKETS.iter().zip(&by_share) {
        println!(
            "| {name} | {n} | {ok} ({:.1} %) | {sp} ({:.1} %) |",
            100.0 * *ok as f64 / (*n).max(1) as f64,
            100.0 * *sp as f64 / (*n).max(1) as f64
        );
    }
    let alarms: usize = without
        .iter()
        .filter(|(k, _)| k.starts_with("accepted") && k.as_str() != "accepted occluded_animal")
        .map(|(_, n)| *n)
        .sum();
    let second = without
        .get("accepted occluded_animal")
        .copied()
        .unwrap_or(0);
    println!(
        "the same frames without the animal (its cluster and the pieces split off it): a non-animal accepted in {alarms} ({:.1} %), the second animal in {second} ({:.1} %)",
        pct(alarms),
        pct(second)
    );
    println!("| without the animal | frames |");
    println!("|---|---|");
    for (k, n) in &without {
        println!("| {k} | {n} |");
    }
    times.sort_by(f64::total_cmp);
    if !times.is_empty() {
        println!(
            "classification per frame (normals + VFH + lookup, all clusters): median {:.2} ms, max {:.2} ms",
            times[times.len() / 2],
            times[times.len() - 1]
        );
    }
    for f in &failures {
        println!("failed: {f}");
    }
    Ok(())
}

/// The scene seeds a library's simulated entries were made from (their `source`
/// `sim:seed=S,...`).
fn sim_seeds(lib: &Library) -> std::collections::BTreeSet<u64> {
    lib.entries()
        .iter()
        .filter_map(|e| e.source.strip_prefix("sim:seed="))
        .filter_map(|rest| rest.split(',').next()?.parse().ok())
        .collect()
}

/// One scene of a run: species, animal family (a trunk family or `mesh`), index.
struct SceneSpec {
    species: Species,
    family: String,
    index: u64,
}

/// The scenes of a run: `scenes` per species and trunk family, and `mesh_scenes` cattle
/// scenes with the mesh animal of `mesh` (when given).
fn scene_specs(scenes: u64, mesh_scenes: u64, mesh: Option<&MeshAnimal>) -> Vec<SceneSpec> {
    let mut v = Vec::new();
    for species in [Species::Cattle, Species::Sheep] {
        for trunk in Trunk::ALL {
            for index in 0..scenes {
                v.push(SceneSpec {
                    species,
                    family: trunk.name().to_string(),
                    index,
                });
            }
        }
    }
    if mesh.is_some() {
        for index in 0..mesh_scenes {
            v.push(SceneSpec {
                species: Species::Cattle,
                family: "mesh".into(),
                index,
            });
        }
    }
    v
}

fn draw_spec(s: &SceneSpec, seed: u64, mesh: Option<&MeshAnimal>) -> SceneDraw {
    match (s.family.as_str(), mesh) {
        ("mesh", Some(m)) => draw_mesh(s.species, m, &dairy_cow_dims(), seed, s.index),
        _ => {
            let trunk = Trunk::ALL
                .into_iter()
                .find(|t| t.name() == s.family)
                .unwrap_or(Trunk::Ellipsoids);
            draw(s.species, trunk, seed, s.index)
        }
    }
}

/// The mesh animal of `--mesh` (default: the repository's dairy cow, from the
/// repository root); `--mesh none`: without.
fn mesh_of(a: &Args) -> Result<Option<MeshAnimal>> {
    let path = a
        .flags
        .get("--mesh")
        .map(String::as_str)
        .unwrap_or(DEFAULT_MESH);
    if path == "none" {
        return Ok(None);
    }
    let m = MeshAnimal::load(Path::new(path)).with_context(|| {
        format!("--mesh {path} (run from the repository root, or give --mesh FILE or --mesh none)")
    })?;
    Ok(Some(m))
}

fn dump_cmd(args: &[String]) -> Result<()> {
    let a = parse(
        args,
        &[
            "-o",
            "--scenes",
            "--mesh-scenes",
            "--seed",
            "--mesh",
            "--neighbours",
            "--library",
            "--model",
        ],
        &[],
    )?;
    let out = a.flags.get("-o").context("dump needs -o FILE")?;
    let k_near: usize = a.number("--neighbours", 0)?;
    let c = classifier(&a)?;
    let scenes: u64 = a.number("--scenes", 100)?;
    let mesh_scenes: u64 = a.number("--mesh-scenes", scenes)?;
    let seed: u64 = a.number("--seed", HELD_OUT_SEED)?;
    let mesh = mesh_of(&a)?;
    let mut text = String::from(
        "frame\tspecies\tfamily\tindex\tlabel\tclass\tpurity\ttrue_species\tpoints\trange_m\tcamera_z\ttop_m\tbottom_m\tlength_m\twidth_m\tdiagonal_m\tsigma0\tsigma1\tsigma2\tnormal_z\taccepted\tdecided_species\tranked_neighbours\texact_neighbours\tanimal_votes\tcandidate\tbands\tlow\ttrunk\tbearing_lo\tbearing_hi\tcentre_bearing\tnear_m\tvfh\n",
    );
    for (f, s) in scene_specs(scenes, mesh_scenes, mesh.as_ref())
        .iter()
        .enumerate()
    {
        let d = draw_spec(s, seed, mesh.as_ref());
        let Ok(frame) = simulate(&d) else { continue };
        let labels = frame
            .clusters
            .field("label")
            .context("label field")?
            .to_u32_vec();
        let decisions = c.classify(&frame.clusters, frame.viewpoint)?;
        for t in &frame.truth {
            let points: Vec<[f32; 3]> = frame
                .clusters
                .points()
                .iter()
                .zip(&labels)
                .filter(|(_, l)| **l == t.label)
                .map(|(p, _)| *p)
                .collect();
            if points.is_empty() {
                continue;
            }
            let g = shape_features(&points);
            let dec = decisions.iter().find(|d| d.label == t.label);
            let near_text = |sig: Option<Vfh>| -> String {
                match sig {
                    Some(sig) if k_near > 0 => c
                        .library()
                        .nearest(&sig, &g.scale(), k_near, Search::Linear)
                        .iter()
                        .map(|n| {
                            let e = &c.library().entries()[n.index];
                            format!(
                                "{}/{}/{:.1}/{:.2}",
                                e.class,
                                e.species.as_deref().unwrap_or("-"),
                                n.distance,
                                e.top_m()
                            )
                        })
                        .collect::<Vec<_>>()
                        .join(","),
                    _ => "-".into(),
                }
            };
            let enough = points.len() >= 30;
            let cap = c.params.sample_points;
            let ranked = if enough {
                ranking_signature(&points, cap, NORMAL_RADIUS_M, frame.viewpoint).ok()
            } else {
                None
            };
            let exact = if enough {
                signature(&points, NORMAL_RADIUS_M, frame.viewpoint).ok()
            } else {
                None
            };
            let sil = silhouette(&points, frame.viewpoint);
            let study = format!(
                "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.4}\t{:.4}\t{:.4}\t{:.3}",
                dec.is_some_and(|d| d.accepted),
                dec.and_then(|d| d.species.clone()).unwrap_or("-".into()),
                near_text(ranked),
                near_text(exact),
                dec.map_or(0, |d| d.animal_votes),
                dec.is_some_and(|d| d.candidate),
                sil.bands.map(|b| b.to_string()).join(","),
                sil.low,
                sil.trunk,
                sil.bearing[0],
                sil.bearing[1],
                sil.centre_bearing,
                sil.near_m
            );
            let n = points.len() as f64;
            let (cx, cy) = points.iter().fold((0.0, 0.0), |(x, y), p| {
                (x + f64::from(p[0]) / n, y + f64::from(p[1]) / n)
            });
            let range =
                (cx - f64::from(frame.viewpoint[0])).hypot(cy - f64::from(frame.viewpoint[1]));
            let sig = if points.len() >= 30 {
                signature(&points, NORMAL_RADIUS_M, frame.viewpoint)
                    .map(|v| {
                        v.0.iter()
                            .map(|b| format!("{b:.4}"))
                            .collect::<Vec<_>>()
                            .join(" ")
                    })
                    .unwrap_or_else(|_| "-".into())
            } else {
                "-".into()
            };
            text.push_str(&format!(
                "{f}\t{}\t{}\t{}\t{}\t{}\t{:.3}\t{}\t{}\t{range:.3}\t{:.3}\t{:.3}\t{:.3}\t{:.3}\t{:.3}\t{:.3}\t{:.4}\t{:.4}\t{:.4}\t{:.3}\t{study}\t{sig}\n",
                species_name(s.species),
                s.family,
                s.index,
                t.label,
                t.class,
                t.purity,
                t.species.map_or("-", species_name),
                points.len(),
                frame.viewpoint[2],
                g.top_m,
                g.bottom_m,
                g.length_m,
                g.width_m,
                g.diagonal_m,
                g.sigma[0],
                g.sigma[1],
                g.sigma[2],
                g.normal_z,
            ));
        }
    }
    std::fs::write(out, text).with_context(|| format!("writing {out}"))?;
    Ok(())
}

fn bench_cmd(args: &[String]) -> Result<()> {
    let a = parse(args, &["--library", "--queries"], &[])?;
    let mut params = ClassifierParams::default();
    if let Some(l) = a.flags.get("--library") {
        params.library_file = l.clone();
    }
    params.search = Search::KdTree;
    let c = Classifier::new(params)?;
    let lib = c.library();
    let n: usize = a.number("--queries", 500)?;
    let queries: Vec<_> = lib
        .entries()
        .iter()
        .cycle()
        .take(n)
        .map(|e| (e.signature.clone(), e.scale))
        .collect();
    let mut results = Vec::new();
    for search in [Search::Linear, Search::KdTree] {
        let mut runs = Vec::new();
        for _ in 0..5 {
            let t0 = Instant::now();
            let mut sink = 0usize;
            for q in &queries {
                sink += lib.nearest(&q.0, &q.1, 5, search)[0].index;
            }
            std::hint::black_box(sink);
            runs.push(t0.elapsed().as_secs_f64() * 1e6 / n as f64);
        }
        runs.sort_by(f64::total_cmp);
        results.push((search, runs[2]));
    }
    println!("| search | library entries | per query (5 nearest, L1), median of 5 runs |");
    println!("|---|---|---|");
    for (s, us) in &results {
        println!("| {s:?} | {} | {us:.1} us |", lib.len());
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rest = args.get(1..).unwrap_or(&[]);
    let r = match args.first().map(String::as_str) {
        Some("build") => build_cmd(rest),
        Some("info") => info_cmd(rest),
        Some("signature") => signature_cmd(rest),
        Some("confusion") => confusion_cmd(rest),
        Some("bench") => bench_cmd(rest),
        Some("dump") => dump_cmd(rest),
        Some("--help" | "-h" | "help") => {
            print!("{USAGE}");
            Ok(())
        }
        _ => Err(anyhow::anyhow!("{USAGE}")),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
