//! The classifier node and the library tool at their process boundary: offline runs on
//! held-out simulated scenes (the animal's cluster passed on, the detection filled), a
//! frame without an animal, bad parameters, and `vfh_library` on files.

use livestock_perception::bag::BagReader;
use livestock_perception::camera::{Label, Scene, Shape, Vec3};
use livestock_perception::camera::{Species, Trunk};
use livestock_perception::classify::boost::Model;
use livestock_perception::classify::scenes::{draw, simulate, visible_share, SimFrame};
use livestock_perception::classify::{model_feature_names, Classifier, ClassifierParams, Library};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::write_cloud;
use livestock_perception::msg::Detection3DArray;
use std::path::Path;
use std::process::{Command, Output};

const NODE: &str = env!("CARGO_BIN_EXE_vfh_classifier");
const TOOL: &str = env!("CARGO_BIN_EXE_vfh_library");

fn run(exe: &str, args: &[&str]) -> Output {
    Command::new(exe)
        .args(args)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("binary runs")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A held-out scene (seed far from the library's).
fn scene(species: Species, index: u64) -> SimFrame {
    simulate(&draw(species, Trunk::Loft, 97_000, index)).expect("simulates")
}

fn viewpoint_arg(f: &SimFrame) -> String {
    let v = f.viewpoint;
    format!("viewpoint:=[{}, {}, {}]", v[0], v[1], v[2])
}

/// Runs the node offline on `clusters`; returns (animal clouds, detections).
fn classify_offline(
    dir: &Path,
    clusters: &Cloud,
    viewpoint: &str,
) -> (Vec<Cloud>, Vec<Detection3DArray>) {
    classify_offline_with(dir, clusters, &[viewpoint])
}

/// [`classify_offline`] with the parameters `params` (each `name:=value`).
fn classify_offline_with(
    dir: &Path,
    clusters: &Cloud,
    params: &[&str],
) -> (Vec<Cloud>, Vec<Detection3DArray>) {
    let input = dir.join("clusters.pcd");
    let bag = dir.join("animal.mcap");
    let _ = std::fs::remove_file(&bag);
    write_cloud(&input, clusters).expect("writes");
    let mut args = vec!["--input", s(&input), "--output", s(&bag), "--ros-args"];
    for p in params {
        args.extend(["-p", p]);
    }
    let out = run(NODE, &args);
    assert!(out.status.success(), "{}", text(&out));
    let (mut clouds, mut dets) = (Vec::new(), Vec::new());
    for m in BagReader::open(&bag).expect("bag opens") {
        let m = m.expect("message");
        match m.topic() {
            "/barn/animal/points" => clouds.push(m.decode_cloud().expect("PointCloud2")),
            "/barn/animal/detections" => {
                dets.push(m.decode::<Detection3DArray>().expect("detections"))
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    (clouds, dets)
}

/// How many points of `out` come from each class of the scene's clusters (a point found
/// by its coordinates in the clusters cloud), and how many from the cluster `label`.
fn classes_in(f: &SimFrame, out: &Cloud, label: u32) -> (Vec<(&'static str, usize)>, usize) {
    let labels = f.clusters.field("label").expect("label").to_u32_vec();
    let key = |p: &[f32; 3]| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()];
    let of: std::collections::HashMap<[u32; 3], u32> = f
        .clusters
        .points()
        .iter()
        .zip(&labels)
        .map(|(p, &l)| (key(p), l))
        .collect();
    let mut counts: Vec<(&'static str, usize)> = Vec::new();
    let mut own = 0;
    for p in out.points() {
        let l = *of.get(&key(p)).expect("an input point");
        own += usize::from(l == label);
        let class = f.truth[l as usize].class;
        match counts.iter_mut().find(|c| c.0 == class) {
            Some(c) => c.1 += 1,
            None => counts.push((class, 1)),
        }
    }
    (counts, own)
}

/// `out` holds every point of the animal's cluster `label` and otherwise only pieces of
/// the animal (clusters the scene's clutter split off it, which join it).
fn the_animal_with_its_pieces(f: &SimFrame, out: &Cloud, label: u32) {
    let (counts, own) = classes_in(f, out, label);
    assert_eq!(
        own, f.truth[label as usize].len,
        "every point of the animal's cluster"
    );
    only_the_animal(&counts);
}

/// `counts` (class, points) holds the animal and pieces of it, nothing else.
fn only_the_animal(counts: &[(&str, usize)]) {
    assert!(
        counts
            .iter()
            .all(|c| c.0 == "animal" || c.0 == "animal_part"),
        "nothing but the animal: {counts:?}"
    );
}

#[test]
fn offline_the_animal_goes_on_with_its_detection() {
    let dir = tempfile::tempdir().expect("temp dir");
    for (species, index, name) in [(Species::Cattle, 1, "cattle"), (Species::Sheep, 2, "sheep")] {
        let f = scene(species, index);
        let animal = f
            .truth
            .iter()
            .find(|t| t.class == "animal")
            .expect("an animal cluster");
        let (clouds, dets) = classify_offline(dir.path(), &f.clusters, &viewpoint_arg(&f));
        assert_eq!(clouds.len(), 1, "{name}: one animal cloud");
        the_animal_with_its_pieces(&f, &clouds[0], animal.label);
        assert!(
            clouds[0].field("label").is_none(),
            "the label field is dropped"
        );
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].detections.len(), 1);
        let d = &dets[0].detections[0];
        assert_eq!(d.results[0].hypothesis.class_id, name);
        let score = d.results[0].hypothesis.score;
        assert!(score > 0.0 && score <= 1.0, "{score}");
        let top = clouds[0]
            .points()
            .iter()
            .map(|p| p[2])
            .fold(f32::MIN, f32::max);
        let box_top = d.bbox.center.position.z + 0.5 * d.bbox.size.z;
        assert!(
            (box_top - f64::from(top)).abs() < 1e-4,
            "the box holds the cloud"
        );
    }
}

/// The animal's cluster cut in two at 85 % of its height (the back above a crush's top
/// rail, a cluster of its own): the accepted part comes with the other, unless
/// `pieces.join_m` is 0.
#[test]
fn offline_the_animal_comes_with_the_strip_a_rail_cut_off() {
    use livestock_perception::cloud::Field;
    let dir = tempfile::tempdir().expect("temp dir");
    let f = scene(Species::Cattle, 1);
    let animal = f
        .truth
        .iter()
        .position(|t| t.class == "animal")
        .expect("an animal cluster");
    let mut labels = f.clusters.field("label").expect("label").to_u32_vec();
    let top = (0..f.clusters.len())
        .filter(|&i| labels[i] as usize == animal)
        .map(|i| f.clusters.points()[i][2])
        .fold(f32::MIN, f32::max);
    let strip_label = f.truth.len() as u32;
    let mut strip = 0;
    for (i, p) in f.clusters.points().iter().enumerate() {
        if labels[i] as usize == animal && p[2] > 0.85 * top {
            labels[i] = strip_label;
            strip += 1;
        }
    }
    assert!(strip > 20, "{strip} points above the cut");
    let mut cut = f.clusters.clone();
    cut.remove_field("label");
    cut.add_field(Field::from_u32("label", &labels))
        .expect("one per point");
    let (clouds, _) = classify_offline(dir.path(), &cut, &viewpoint_arg(&f));
    assert_eq!(clouds.len(), 1);
    let mut whole = f.clone();
    whole.clusters = cut.clone();
    whole.truth.push(f.truth[animal].clone());
    let (counts, band) = classes_in(&whole, &clouds[0], animal as u32);
    let (_, above) = classes_in(&whole, &clouds[0], strip_label);
    assert_eq!(
        (band, above),
        (f.truth[animal].len - strip, strip),
        "the band and the strip"
    );
    only_the_animal(&counts);
    let (alone, _) = classify_offline_with(
        dir.path(),
        &cut,
        &[&viewpoint_arg(&f), "pieces.join_m:=0.0"],
    );
    assert_eq!(alone.len(), 1);
    // Without the join, one of the two goes on alone (here the back above the cut).
    let (_, band) = classes_in(&whole, &alone[0], animal as u32);
    let (_, above) = classes_in(&whole, &alone[0], strip_label);
    assert!(
        (band, above) == (f.truth[animal].len - strip, 0) || (band, above) == (0, strip),
        "one part alone: {band} + {above} points"
    );
    assert_eq!(band + above, alone[0].len());
}

#[test]
fn a_frame_without_an_animal_publishes_an_empty_detections_array() {
    let dir = tempfile::tempdir().expect("temp dir");
    let f = scene(Species::Cattle, 1);
    let labels = f.clusters.field("label").expect("label").to_u32_vec();
    let keep: Vec<usize> = (0..f.clusters.len())
        .filter(|&i| !f.truth[labels[i] as usize].class.contains("animal"))
        .collect();
    assert!(!keep.is_empty(), "the scene has clutter");
    let clutter = f.clusters.select(&keep);
    let (clouds, dets) = classify_offline(dir.path(), &clutter, &viewpoint_arg(&f));
    assert!(clouds.is_empty(), "no animal cloud");
    assert_eq!(dets.len(), 1);
    assert!(dets[0].detections.is_empty());
}

#[test]
fn held_out_scenes_pick_the_animal() {
    // A few held-out frames in-process (the full table: `vfh_library confusion`).
    let c = Classifier::new(ClassifierParams::default()).expect("the shipped library loads");
    let mut right = 0u64;
    let n = 8;
    for i in 0..n {
        let species = if i % 2 == 0 {
            Species::Cattle
        } else {
            Species::Sheep
        };
        let f = simulate(&draw(species, Trunk::Ellipsoids, 98_000, i)).expect("simulates");
        let d = c.classify(&f.clusters, f.viewpoint).expect("classifies");
        let ok = d
            .iter()
            .all(|d| d.accepted == (f.truth[d.label as usize].class == "animal"))
            && d.iter().any(|d| {
                d.accepted
                    && d.species.as_deref() == Some(if i % 2 == 0 { "cattle" } else { "sheep" })
            });
        right += u64::from(ok);
    }
    assert!(right >= n - 1, "{right} of {n} frames right");
}

/// A model that gives every cluster the same probability `p` of being the animal.
fn constant_model(p: f64) -> Model {
    let names = model_feature_names();
    let mut text = format!(
        "format livestock_perception/boosted_trees\nversion 1\nfeatures {}\n",
        names.len()
    );
    for n in &names {
        text.push_str(&format!("feature {n}\n"));
    }
    text.push_str(&format!("base {}\ntrees 0\n", (p / (1.0 - p)).ln()));
    Model::from_text(&text).expect("a valid model")
}

#[test]
fn the_animal_model_overrides_and_vetoes_the_votes() {
    let f = scene(Species::Cattle, 4);
    let accepted = |c: &Classifier| -> Vec<u32> {
        c.classify(&f.clusters, f.viewpoint)
            .expect("classifies")
            .iter()
            .filter(|d| d.accepted)
            .map(|d| d.label)
            .collect()
    };
    let animal = f
        .truth
        .iter()
        .find(|t| t.class == "animal")
        .expect("an animal")
        .label;
    let votes_only = ClassifierParams {
        model_file: "none".into(),
        ..ClassifierParams::default()
    };
    let mut c = Classifier::new(votes_only.clone()).expect("loads");
    assert!(c.model().is_none());
    assert_eq!(
        accepted(&c),
        vec![animal],
        "the votes alone pick the animal"
    );
    // As likely as anything else: the votes' choice stands.
    c.set_model(Some(constant_model(0.9))).expect("fits");
    assert_eq!(accepted(&c), vec![animal]);
    // Unlikely by the model: the votes' choice stands (`model_reject` is off by
    // default), and is rejected under a `model_reject` above the model's probability.
    c.set_model(Some(constant_model(0.001))).expect("fits");
    assert_eq!(accepted(&c), vec![animal]);
    let mut vetoing = Classifier::new(ClassifierParams {
        model_reject: 0.01,
        ..votes_only.clone()
    })
    .expect("loads");
    vetoing
        .set_model(Some(constant_model(0.001)))
        .expect("fits");
    assert_eq!(accepted(&vetoing), Vec::<u32>::new());
    // No candidate by the votes (every one of 9 neighbours would have to be an animal
    // within a distance of 1): the model's likeliest is accepted when it reaches
    // model_min, never otherwise.
    let mut strict = Classifier::new(ClassifierParams {
        max_distance: 1.0,
        ..votes_only
    })
    .expect("loads");
    assert_eq!(accepted(&strict), Vec::<u32>::new());
    strict.set_model(Some(constant_model(0.9))).expect("fits");
    assert_eq!(accepted(&strict).len(), 1);
    strict.set_model(Some(constant_model(0.2))).expect("fits");
    assert_eq!(accepted(&strict), Vec::<u32>::new());
    // The shipped model is loaded by default, and picks the animal here too.
    let shipped = Classifier::new(ClassifierParams::default()).expect("loads");
    assert_eq!(shipped.model().map(|m| m.len()), Some(100));
    assert_eq!(accepted(&shipped), vec![animal]);
    // A model of other features is refused, naming the file.
    let other = Model::from_text(
        "format livestock_perception/boosted_trees\nversion 1\nfeatures 1\nfeature x\nbase 0\ntrees 0\n",
    )
    .expect("parses");
    let e = c.set_model(Some(other)).expect_err("refused").to_string();
    assert!(e.contains("features"), "{e}");
}

#[test]
fn the_visible_share_is_what_the_clutter_leaves_of_the_animal() {
    let d = draw(Species::Cattle, Trunk::Ellipsoids, 97_000, 4);
    // The floor and the animal alone: all of it.
    let mut alone = d.clone();
    alone.scene = Scene::new();
    alone.classes.clear();
    for (o, class) in d.scene.objects().iter().zip(&d.classes) {
        if matches!(*class, "floor" | "animal") {
            alone.scene.add(o.shape.clone(), o.label);
            alone.classes.push(class);
        }
    }
    assert_eq!(visible_share(&alone), 1.0);
    // A metre-wide block halfway between the camera and the animal hides most of it.
    let mut blocked = alone.clone();
    let p = &d.case.placement;
    let mid = 0.5 * (d.pose.position + Vec3::new(p.x, p.y, 0.6));
    blocked.scene.add(
        Shape::aabb(mid - Vec3::repeat(0.5), mid + Vec3::repeat(0.5)),
        Label::Bale,
    );
    blocked.classes.push("bale");
    let share = visible_share(&blocked);
    assert!((0.0..0.5).contains(&share), "{share}");
}

#[test]
fn bad_parameters_exit_non_zero_naming_them() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("clusters.pcd");
    write_cloud(&input, &scene(Species::Sheep, 3).clusters).expect("writes");
    let bag = dir.path().join("out.mcap");
    for (name, value) in [
        ("max_distance", "0.0"),
        ("k", "0"),
        ("viewpoint", "[1.0, 2.0]"),
        ("search", "fast"),
        ("library_file", "/nonexistent/lib.txt"),
        ("size_weight", "-1.0"),
        ("min_votes", "0"),
        ("min_votes", "10"),
        ("standing_bonus", "-1"),
        ("model_file", "/nonexistent/model.txt"),
        ("model_min", "1.5"),
        ("model_reject", "-0.1"),
        ("pieces.join_m", "-0.1"),
        ("pieces.share", "1.5"),
        ("pieces.along_share", "nan"),
    ] {
        let out = run(
            NODE,
            &[
                "--input",
                s(&input),
                "--output",
                s(&bag),
                "--ros-args",
                "-p",
                &format!("{name}:={value}"),
            ],
        );
        assert!(!out.status.success(), "{name}:={value} accepted");
        assert!(text(&out).contains(name), "{name}: {}", text(&out));
    }
}

#[test]
fn the_library_tool_builds_describes_and_prints_signatures() {
    let dir = tempfile::tempdir().expect("temp dir");
    // signature: PCL's bun0 carries normals.
    let bun0 = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pcl/bun0.pcd");
    let out = run(TOOL, &["signature", s(&bun0)]);
    assert!(out.status.success(), "{}", text(&out));
    let v: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(|w| w.parse().expect("numbers"))
        .collect();
    assert_eq!(v.len(), 308);
    let mass: f64 = v.iter().sum();
    assert!((mass - 400.8).abs() < 0.5, "{mass}");
    // build from labelled files, then info.
    let f = scene(Species::Cattle, 4);
    let labels = f.clusters.field("label").expect("label").to_u32_vec();
    let pick = |class: &str| -> Cloud {
        let t = f
            .truth
            .iter()
            .find(|t| t.class == class)
            .expect("the class is in the scene");
        let idx: Vec<usize> = (0..labels.len())
            .filter(|&i| labels[i] == t.label)
            .collect();
        let c = f.clusters.select(&idx);
        Cloud::new(c.points().to_vec())
    };
    let cow = dir.path().join("cow.pcd");
    write_cloud(&cow, &pick("animal")).expect("writes");
    let lib = dir.path().join("lib.txt");
    let model = dir.path().join("model.txt");
    let out = run(
        TOOL,
        &[
            "build",
            "-o",
            s(&lib),
            &format!("cattle/animal={}", s(&cow)),
            &format!("-/bunny={}", s(&bun0)),
            "--model",
            s(&model),
        ],
    );
    assert!(out.status.success(), "{}", text(&out));
    // Two clusters are too few for a split: the model is the animals' share alone.
    let m = Model::from_text(&std::fs::read_to_string(&model).expect("reads")).expect("parses");
    assert_eq!(m.features(), model_feature_names().as_slice());
    assert!(
        (m.probability(&[]) - 0.5).abs() < 1e-9,
        "{}",
        m.probability(&[])
    );
    let out = run(TOOL, &["info", s(&lib)]);
    assert!(out.status.success(), "{}", text(&out));
    let info = text(&out);
    assert!(
        info.contains("entries 2") && info.contains("version 2"),
        "{info}"
    );
    let parsed =
        Library::from_text(&std::fs::read_to_string(&lib).expect("reads")).expect("parses");
    assert_eq!(parsed.entries()[0].class, "animal");
    // Errors name the problem.
    let out = run(TOOL, &["build", "-o", s(&lib), "cattle/animal"]);
    assert!(
        !out.status.success() && text(&out).contains("SPECIES/CLASS=PATH"),
        "{}",
        text(&out)
    );
    let out = run(
        TOOL,
        &["build", "-o", s(&lib), &format!("-/animal={}", s(&cow))],
    );
    assert!(
        !out.status.success() && text(&out).contains("needs a species"),
        "{}",
        text(&out)
    );
    std::fs::write(&lib, "format livestock_perception/vfh_library\nversion 7\n").expect("writes");
    let out = run(TOOL, &["info", s(&lib)]);
    assert!(
        !out.status.success() && text(&out).contains("version 7"),
        "{}",
        text(&out)
    );
    let out = run(TOOL, &["signature", "/nonexistent.pcd"]);
    assert!(
        !out.status.success() && text(&out).contains("nonexistent"),
        "{}",
        text(&out)
    );
}

/// Over DDS (ROS_DOMAIN_ID 50-59): `bag play --loop` publishes two clusters frames (a
/// scene with its animal, then the same scene's clutter alone) on /barn/clusters, the
/// node picks the animal, and `bag record` gets `animal/points` for the first frame only
/// and an `animal/detections` array for each (empty for the second). Looping: a frame
/// sent before every endpoint has matched may be lost; what arrives must be right.
#[test]
fn over_dds_clusters_in_animal_and_detections_out() {
    use livestock_perception::bag::BagWriter;
    use livestock_perception::node::qos;
    use std::process::{Child, Stdio};
    use std::time::{Duration, Instant};

    fn wait(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(status) = child.try_wait().expect("wait works") {
                return status;
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{what} did not finish within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    const BAG: &str = env!("CARGO_BIN_EXE_bag");
    let domain = (50 + std::process::id() % 10).to_string();
    let dir = tempfile::tempdir().expect("temp dir");
    let f = scene(Species::Cattle, 1);
    let animal = f
        .truth
        .iter()
        .find(|t| t.class == "animal")
        .expect("an animal cluster")
        .label;
    let labels = f.clusters.field("label").expect("label").to_u32_vec();
    let keep: Vec<usize> = (0..f.clusters.len())
        .filter(|&i| !f.truth[labels[i] as usize].class.contains("animal"))
        .collect();
    let clutter = f.clusters.select(&keep);
    let input = dir.path().join("clusters.mcap");
    let recorded = dir.path().join("animal.mcap");
    let (t1, t2) = (1_000_000_000u64, 2_000_000_000u64);
    {
        let mut w = BagWriter::create(&input).expect("creates");
        let h = w
            .add_topic(
                "/barn/clusters",
                "sensor_msgs/msg/PointCloud2",
                &qos::CLOUD_OUT,
            )
            .expect("topic");
        for (t, c) in [(t1, &f.clusters), (t2, &clutter)] {
            let c = c.clone().with_header("ground", t as i64);
            w.write_cloud(h, t, &c).expect("writes");
        }
        w.finish().expect("finishes");
    }
    let spawn = |exe: &str, args: &[&str]| -> Child {
        Command::new(exe)
            .args(args)
            .env("ROS_DOMAIN_ID", &domain)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starts")
    };
    let mut recorder = spawn(
        BAG,
        &[
            "record",
            "-o",
            s(&recorded),
            "/barn/animal/points",
            "/barn/animal/detections",
            "--type",
            "/barn/animal/points:=sensor_msgs/msg/PointCloud2",
            "--type",
            "/barn/animal/detections:=vision_msgs/msg/Detection3DArray",
            "--max-messages",
            "6",
        ],
    );
    let vp = viewpoint_arg(&f);
    let mut node = spawn(NODE, &["--ros-args", "-p", &vp]);
    let mut player = spawn(
        BAG,
        &["play", s(&input), "--loop", "--wait-for-readers", "20"],
    );
    let status = wait(&mut recorder, Duration::from_secs(90), "bag record");
    for c in [&mut player, &mut node] {
        let _ = c.kill();
        let _ = c.wait();
    }
    assert!(status.success(), "bag record failed");
    let (mut clouds, mut dets) = (Vec::new(), Vec::new());
    for m in BagReader::open(&recorded).expect("bag opens") {
        let m = m.expect("message");
        match m.topic() {
            "/barn/animal/points" => clouds.push(m.decode_cloud().expect("PointCloud2")),
            "/barn/animal/detections" => {
                dets.push(m.decode::<Detection3DArray>().expect("detections"))
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!(clouds.len() + dets.len(), 6);
    assert!(!clouds.is_empty(), "an animal cloud");
    for c in &clouds {
        the_animal_with_its_pieces(&f, c, animal);
        assert_eq!(c.stamp_ns, t1 as i64, "only for the frame with the animal");
    }
    let stamp = |d: &Detection3DArray| {
        i64::from(d.header.stamp.sec) * 1_000_000_000 + i64::from(d.header.stamp.nanosec)
    };
    let (mut with, mut without) = (0, 0);
    for d in &dets {
        if stamp(d) == t1 as i64 {
            assert_eq!(d.detections.len(), 1);
            assert_eq!(d.detections[0].results[0].hypothesis.class_id, "cattle");
            with += 1;
        } else {
            assert_eq!(stamp(d), t2 as i64);
            assert!(d.detections.is_empty(), "no animal: an empty array");
            without += 1;
        }
    }
    assert!(
        with > 0 && without > 0,
        "both frames' detections: {with} and {without}"
    );
}
