//! The measurer against the simulator's exact truth, on fixed seeds never used while
//! tuning it (`accuracy` prints the same table for any seed). Each dimension has its
//! error budget written here; a change that pushes a mean relative error past it fails.
//!
//! Budgets are what the measurer reaches today, with a margin, and never looser than
//! the project's goal (1 % linear, 2.5 % girth) where a dimension meets it, so a mean
//! that passes its goal fails; see the README's accuracy table for both.

use livestock_perception::accuracy::{self, stats, Mode, Outcome};
use livestock_perception::camera::barn::Trunk;
use livestock_perception::measure::{measure, MeasureError, MeasureParams};
use livestock_perception::species::Species;

fn run(mode: Mode, cattle: u64, sheep: u64, seed: u64) -> Vec<Outcome> {
    run_trunk(mode, Trunk::Ellipsoids, cattle, sheep, seed)
}

fn run_trunk(mode: Mode, trunk: Trunk, cattle: u64, sheep: u64, seed: u64) -> Vec<Outcome> {
    let params = MeasureParams::default();
    let mut out = Vec::new();
    for (species, n) in [(Species::Cattle, cattle), (Species::Sheep, sheep)] {
        for i in 0..n {
            let case = accuracy::case_of(species, trunk, seed, i);
            out.push(accuracy::run(&case, mode, &params).expect("the chain runs"));
        }
    }
    out
}

/// `(dimension, largest mean relative error, most animals it may be NaN on)`.
fn check(outcomes: &[Outcome], budget: &[(&str, f64, usize)]) {
    let failed = outcomes.iter().filter(|o| o.measured.is_err()).count();
    assert_eq!(failed, 0, "every animal is measured");
    for d in stats(outcomes) {
        let (_, mean, missing) = budget
            .iter()
            .find(|b| b.0 == d.name)
            .copied()
            .unwrap_or_else(|| panic!("no budget for {}", d.name));
        assert!(
            d.missing <= missing,
            "{}: not measured on {} animals (at most {missing})",
            d.name,
            d.missing
        );
        if mean.is_finite() && !d.errors.is_empty() {
            assert!(
                d.mean_abs() <= mean,
                "{}: mean relative error {:.3}% over its budget {:.3}%",
                d.name,
                100.0 * d.mean_abs(),
                100.0 * mean
            );
        }
    }
}

#[test]
fn the_rig_measures_cattle_and_sheep_within_budget() {
    let outcomes = run(Mode::Rig, 12, 6, 20_261_215);
    check(
        &outcomes,
        &[
            ("withers_height", 0.005, 0),
            ("hip_height", 0.005, 0),
            ("back_height", 0.005, 0),
            ("chest_depth", 0.008, 1),
            ("chest_width", 0.015, 2),
            ("rump_width", 0.008, 3),
            ("body_length", 0.006, 1),
            ("heart_girth", 0.01, 2),
        ],
    );
}

/// 12 cattle and 6 sheep of seed 20261215 in a crush, through the chain in `mode`.
fn in_a_crush(mode: Mode) -> Vec<Outcome> {
    in_a_crush_of(mode, Trunk::Ellipsoids)
}

/// [`in_a_crush`] with the trunk family `trunk`.
fn in_a_crush_of(mode: Mode, trunk: Trunk) -> Vec<Outcome> {
    let params = MeasureParams::default();
    let setup = accuracy::RangeSetup {
        crush: true,
        ..Default::default()
    };
    let mut outcomes = Vec::new();
    for (species, n) in [(Species::Cattle, 12), (Species::Sheep, 6)] {
        for i in 0..n {
            let case = accuracy::case_of(species, trunk, 20_261_215, i);
            outcomes.push(accuracy::run_with(&case, mode, &params, &setup).expect("runs"));
        }
    }
    outcomes
}

/// A side frame of a loft animal in a crush: the rails cut it into strips none of
/// which alone looks like an animal to the classifier; judged with their pieces
/// (`Classifier::classify_with_pieces`) they do. Seed 20261215: missed in 5 of 18
/// frames, in 9 without the second round.
#[test]
fn in_a_crush_the_classifier_judges_the_strips_with_their_pieces() {
    let outcomes = in_a_crush_of(Mode::Frame, Trunk::Loft);
    let missed = outcomes
        .iter()
        .filter(|o| o.measured.as_ref().is_err_and(|e| e == accuracy::MISSED))
        .count();
    assert!(missed <= 5, "the classifier missed {missed} of 18 animals");
}

/// The loft trunk family (superellipse sections along a curved dorsal line), built apart
/// from the measurer and never tuned on.
/// The animal in a crush (`accuracy --crush`): the segmenter takes the rails out
/// (`segment::rails`, `rails.min_length` 1 m) and the strips they leave join the largest
/// (`segment::join_pieces`). Seed 20261215: body length measured on 15 of 18 at 0.44 %,
/// chest width 1.18 %, girth 0.98 %. Without the rails taken out the rails that came
/// within the cluster tolerance were read as flanks (chest width 11.4 %, girth 6.7 %,
/// body length on 11); without the join, body length on 3.
#[test]
fn in_a_crush_the_rig_takes_the_rails_out_and_joins_the_strips() {
    let outcomes = in_a_crush(Mode::Rig);
    for d in stats(&outcomes) {
        let (budget, most_nan) = match d.name {
            "withers_height" | "back_height" => (0.005, 0),
            "hip_height" => (0.006, 0),
            "body_length" => (0.01, 5),
            "chest_width" => (0.02, 9),
            "rump_width" => (0.02, 11),
            "heart_girth" => (0.015, 6),
            _ => continue,
        };
        assert!(
            d.missing <= most_nan,
            "{}: {} not measured",
            d.name,
            d.missing
        );
        assert!(
            d.mean_abs() <= budget,
            "{}: mean relative error {:.3}%",
            d.name,
            100.0 * d.mean_abs()
        );
    }
}

/// Largest relative error of a height from one side frame in a crush, when it is not
/// NaN and the confidence is above [`CRUSH_FRAME_LOW_CONFIDENCE`].
const CRUSH_FRAME_HEIGHT_MAX_ERROR: f64 = 0.03;
/// A frame measured with less confidence than this says it is not to be trusted.
const CRUSH_FRAME_LOW_CONFIDENCE: f32 = 0.2;

/// One side frame of an animal in a crush: the back above the top rail joins the band
/// below it (`segment::join_pieces`), and a top at the lower edge of the top rail's
/// shadow is not read as a height (`measure::shadow`). Seed 20261215: 10 of 18 animals
/// measured (the classifier misses some, some have no trunk); 9 of them read every
/// height 11-16 % low before either change, at confidence 0.5; now only a calf at
/// confidence 0.15.
#[test]
fn in_a_crush_a_single_frame_reads_no_height_off_the_top_rail() {
    let mut heights = 0;
    for o in in_a_crush(Mode::Frame) {
        let Ok(m) = &o.measured else { continue };
        if m.confidence < CRUSH_FRAME_LOW_CONFIDENCE {
            continue;
        }
        for (name, truth, got) in [
            ("withers_height", o.truth.withers_height, m.withers_height_m),
            ("hip_height", o.truth.hip_height, m.hip_height_m),
            ("back_height", o.truth.back_height, m.back_height_m),
        ] {
            if got.is_finite() {
                heights += 1;
                let err = (got - truth).abs() / truth;
                assert!(
                    err <= CRUSH_FRAME_HEIGHT_MAX_ERROR,
                    "{} {}: {name} {:.2}% off at confidence {:.2}",
                    o.case.build,
                    o.case.noise_seed,
                    100.0 * err,
                    m.confidence
                );
            }
        }
    }
    // The test is not passed by reading nothing.
    assert!(heights >= 18, "only {heights} heights read");
}

#[test]
fn the_rig_measures_the_loft_trunk_family_within_budget() {
    let outcomes = run_trunk(Mode::Rig, Trunk::Loft, 8, 4, 4_242);
    check(
        &outcomes,
        &[
            ("withers_height", 0.006, 0),
            ("hip_height", 0.008, 0),
            ("back_height", 0.006, 0),
            // 0.83 %, one sheep NaN. The sheep's squarer underside is bridged by a
            // superellipse (`underside_floor`); by the ellipse alone three of the four
            // were NaN (its bottom too far below the seen points) and one 3.9 % deep.
            ("chest_depth", 0.01, 1),
            ("chest_width", 0.015, 1),
            // 0.58 %; 0.86 % with the hips' patch left about the raw top (the rump
            // section cut where a flat rump's highest point happened to lie).
            ("rump_width", 0.007, 2),
            ("body_length", 0.01, 1),
            ("heart_girth", 0.01, 1),
        ],
    );
}

#[test]
fn one_side_frame_measures_heights_and_leaves_widths_nan() {
    let outcomes = run(Mode::Frame, 6, 3, 77_001);
    check(
        &outcomes,
        &[
            // 0.30 / 0.34 / 0.28 % with the silhouette raised by half a point spacing
            // (`measure::profile::TopFit::RisesBeyond`); 0.93 / 1.13 / 1.15 % before.
            ("withers_height", 0.008, 0),
            ("hip_height", 0.008, 0),
            ("back_height", 0.008, 0),
            ("chest_depth", 0.12, 9),
            ("chest_width", f64::NAN, 9),
            ("rump_width", f64::NAN, 9),
            // 0.7 % on these animals (3.2 % before the ends' deeper caps); other seeds
            // are 2-2.6 % from one side (see FRAME_LENGTH_MAX_ERROR).
            ("body_length", 0.015, 5),
            ("heart_girth", 0.2, 9),
        ],
    );
    for o in &outcomes {
        let m = o.measured.as_ref().expect("measured");
        // The far side is never seen: widths are not guessed.
        assert!(m.chest_width_m.is_nan() && m.rump_width_m.is_nan());
        assert!(m.confidence < 0.8, "one side only lowers the confidence");
    }
    never_silently_wrong(&outcomes);
    length_right_or_nan(&outcomes);
}

/// Largest relative error of a body length from one side frame. The view grazes the
/// point of shoulder and the pin bone, so each end is read a centimetre or two short (the
/// README's frame table: 2-2.6 % on average, at most 8.7 % on seed 9001); a length
/// beyond this bound (the point of shoulder found on the neck was 17-34 % long) must be
/// NaN instead.
const FRAME_LENGTH_MAX_ERROR: f64 = 0.1;

/// Every body length that is not NaN is within [`FRAME_LENGTH_MAX_ERROR`] of the
/// truth, and every one that is NaN lowered the confidence.
fn length_right_or_nan(outcomes: &[Outcome]) {
    for o in outcomes {
        let m = o.measured.as_ref().expect("measured");
        right_or_nan(
            o,
            "body_length",
            o.truth.body_length,
            m.body_length_m,
            FRAME_LENGTH_MAX_ERROR,
        );
    }
}

/// `got` (dimension `name` of outcome `o`) is within `max_error` of `truth`, or NaN
/// with the confidence lowered.
fn right_or_nan(o: &Outcome, name: &str, truth: f64, got: f64, max_error: f64) {
    let m = o.measured.as_ref().expect("measured");
    if got.is_finite() {
        assert!(
            (got / truth - 1.0).abs() <= max_error,
            "{} {}: {name} {got:.3} m against {truth:.3} m ({:+.1}%), not NaN",
            o.case.species,
            o.case.build,
            100.0 * (got / truth - 1.0)
        );
    } else {
        assert!(m.confidence < 0.8, "{name} NaN lowers the confidence");
    }
}

/// Side frames of 20 cattle and 10 sheep (seed 20261215, ellipsoids): body length within
/// the frame's goal (1.5 %). 1.22 % with the ends whose quadric rises past the seen
/// points read 1.5 point spacings out (`END_SILHOUETTE_SHORTFALL`), 1.49 % at half a
/// spacing, the heights' shortfall.
#[test]
fn side_frames_read_body_length_within_the_frame_goal() {
    let outcomes = run(Mode::Frame, 20, 10, 20_261_215);
    let length = stats(&outcomes)
        .into_iter()
        .find(|d| d.name == "body_length")
        .expect("body length");
    assert!(
        length.missing <= 8,
        "body length not measured on {}",
        length.missing
    );
    assert!(
        length.mean_abs() <= 0.0135,
        "body length mean relative error {:.3}%",
        100.0 * length.mean_abs()
    );
}

/// One side frame of the animals whose point of shoulder was once found on the neck
/// (seed 9001: cattle 4 and 13, sheep 9; with the loft trunk sheep 15): the neck met
/// the chest's front through a gap in one band first, which raised the chest's front
/// for the bands above. Their body length is within the bound or NaN.
#[test]
fn one_side_frame_body_length_is_right_or_nan() {
    let params = MeasureParams::default();
    let mut outcomes = Vec::new();
    for (species, trunk, index) in [
        (Species::Cattle, Trunk::Ellipsoids, 4),
        (Species::Cattle, Trunk::Ellipsoids, 13),
        (Species::Sheep, Trunk::Ellipsoids, 9),
        (Species::Sheep, Trunk::Loft, 15),
    ] {
        let case = accuracy::case_of(species, trunk, 9001, index);
        outcomes.push(accuracy::run(&case, Mode::Frame, &params).expect("the chain runs"));
    }
    length_right_or_nan(&outcomes);
}

/// One side frame of the loft bull (seed 31001, cattle 3) whose girth section, seen from
/// one side, once gave a chest width 30 % and a girth 5 % short: a parabola through the
/// ends of the top's and the underside's outlines on the far side, with no wall seen
/// between them, bulged past both and passed for the far wall.
#[test]
fn one_side_frame_section_without_a_far_wall_leaves_widths_nan() {
    let case = accuracy::case_of(Species::Cattle, Trunk::Loft, 31_001, 3);
    let o = accuracy::run(&case, Mode::Frame, &MeasureParams::default()).expect("the chain runs");
    let m = o.measured.as_ref().expect("measured");
    assert!(m.chest_width_m.is_nan(), "chest width {}", m.chest_width_m);
    never_silently_wrong(&[o]);
}

/// Largest relative error of a width or girth measured from one side only (the far
/// side completed by symmetry or bracketed by seen side walls); above it the value is a
/// guess and must be NaN instead.
const ONE_SIDE_MAX_ERROR: f64 = 0.05;

/// Every single-side width and girth that is not NaN is within [`ONE_SIDE_MAX_ERROR`]
/// of the truth, and every one that is NaN lowered the confidence.
fn never_silently_wrong(outcomes: &[Outcome]) {
    for o in outcomes {
        let m = o.measured.as_ref().expect("measured");
        let t = &o.truth;
        for (name, truth, got) in [
            ("chest_width", t.chest_width, m.chest_width_m),
            ("rump_width", t.rump_width, m.rump_width_m),
            ("heart_girth", t.heart_girth, m.heart_girth_m),
        ] {
            right_or_nan(o, name, truth, got, ONE_SIDE_MAX_ERROR);
        }
    }
}

/// Walks past one side camera, stitched into one model: the far side is never seen. The
/// calf (seed 123, cattle 8) and the ram (seed 123, sheep 2) are the animals whose rump
/// width a side wall found at the top of a one-sided section once put 39 % and 47 %
/// short; the others are from a seed never used while developing.
#[test]
fn one_side_sequence_widths_and_girth_are_right_or_nan() {
    let params = MeasureParams::default();
    let mut outcomes = Vec::new();
    for (species, seed, index) in [
        (Species::Cattle, 123, 8),
        (Species::Sheep, 123, 2),
        (Species::Cattle, 31_337, 0),
        (Species::Cattle, 31_337, 1),
        (Species::Sheep, 31_337, 0),
    ] {
        let case = accuracy::case_of(species, Trunk::Ellipsoids, seed, index);
        let walk = accuracy::Walk::of(&case);
        let s = accuracy::run_sequence(&case, &walk, &params, &Default::default())
            .expect("the chain runs");
        outcomes.push(s.outcome);
    }
    never_silently_wrong(&outcomes);
}

/// Two grazing ewes walking past the camera (`accuracy --cattle 0 --sheep 15 --mode
/// sequence`, seed 9001 ellipsoids sheep 14 and seed 31001 loft sheep 6, head pitched 50
/// and 60 degrees) and a ram with the head barely lowered (seed 20261225 loft sheep 14,
/// pitch 16): the walk's model holds the hind legs swung back past the rump, so the rump
/// does not overhang them, and the few stray points in that window once had a negative
/// width that outweighed the neck's overhang: the head end was taken for the tail and
/// body length read 35 %, 31 % and 39 % long.
#[test]
fn a_sheep_walking_keeps_its_head_end() {
    let params = MeasureParams::default();
    for (trunk, seed, index) in [
        (Trunk::Ellipsoids, 9001, 14),
        (Trunk::Loft, 31_001, 6),
        (Trunk::Loft, 20_261_225, 14),
    ] {
        let case = accuracy::case_of(Species::Sheep, trunk, seed, index);
        let walk = accuracy::Walk::of(&case);
        let s = accuracy::run_sequence(&case, &walk, &params, &Default::default())
            .expect("the chain runs");
        let m = s.outcome.measured.as_ref().expect("measured");
        let truth = s.outcome.truth.body_length;
        let error = (m.body_length_m - truth) / truth;
        assert!(
            error.abs() < 0.03,
            "{trunk:?} seed {seed} sheep {index}: body length {:.3} m, truth {truth:.3} m",
            m.body_length_m
        );
    }
}

/// Bulls in a crush, seen by the rig, whose chest's front the middle rail's shadow cuts
/// (`accuracy --cattle 50 --sheep 30 --seed 20261225 --mode rig --crush`, ellipsoids
/// cattle 2, 9 and 14; `--seed 9001`, loft cattle 30 and 46): the bands under the shadow
/// reached short of the chest's front above it, the chest was taken for the neck and
/// body length read 10-22 % short. Now every band is judged for the neck against the
/// chest of its own stretch between such gaps (`SHADOW_BANDS`).
/// Each `(species, trunk, seed, index)` animal of the rig in a crush reads its body
/// length within 2 % of the truth.
fn crush_rig_body_lengths_within_2_percent(cases: &[(Species, Trunk, u64, u64)]) {
    let params = MeasureParams::default();
    let setup = accuracy::RangeSetup {
        crush: true,
        ..Default::default()
    };
    for &(species, trunk, seed, index) in cases {
        let case = accuracy::case_of(species, trunk, seed, index);
        let o = accuracy::run_with(&case, Mode::Rig, &params, &setup).expect("the chain runs");
        let m = o.measured.as_ref().expect("measured");
        let error = (m.body_length_m - o.truth.body_length) / o.truth.body_length;
        assert!(
            error.abs() < 0.02,
            "{species:?} {trunk:?} seed {seed} animal {index}: body length {:.3} m, truth {:.3} m",
            m.body_length_m,
            o.truth.body_length
        );
    }
}

#[test]
fn in_a_crush_the_chest_above_the_rails_shadow_is_not_the_neck() {
    crush_rig_body_lengths_within_2_percent(&[
        (Species::Cattle, Trunk::Ellipsoids, 20_261_225, 2),
        (Species::Cattle, Trunk::Ellipsoids, 20_261_225, 9),
        (Species::Cattle, Trunk::Ellipsoids, 20_261_225, 14),
        (Species::Cattle, Trunk::Loft, 9001, 30),
        (Species::Cattle, Trunk::Loft, 9001, 46),
    ]);
}

/// A crush's post in the animal's cluster (a lowered head touches the front one) is a
/// column of points from the floor up, like a leg, and held more of the leg band's
/// points than the front legs the low rail hid (`accuracy --cattle 50 --sheep 20 --seed
/// 9001 --mode rig --crush`: calf 49 and ram 5, both trunks): it was taken for the front
/// legs, the head end read at the tail and body length 23-30 % long. The segmenter now
/// takes out the posts the rails end at with the rails.
#[test]
fn a_crush_post_is_not_taken_for_the_front_legs() {
    crush_rig_body_lengths_within_2_percent(&[
        (Species::Cattle, Trunk::Ellipsoids, 9001, 49),
        (Species::Sheep, Trunk::Ellipsoids, 9001, 5),
        (Species::Cattle, Trunk::Loft, 9001, 49),
    ]);
}

/// A lamb in the rig whose chest's front is hidden below its neck (`accuracy --cattle 0
/// --sheep 28 --seed 20261225 --mode rig --trunk loft`, sheep 27): twelve points in
/// three bands, whose fit put the point of shoulder 0.21 m beyond them and body length
/// 9.7 % long. An end read that far past its seen points is not a measurement: body
/// length is NaN, and the note says why; the rest is measured as before.
#[test]
fn an_end_read_far_beyond_its_points_is_not_measured() {
    let params = MeasureParams::default();
    let case = accuracy::case_of(Species::Sheep, Trunk::Loft, 20_261_225, 27);
    let o = accuracy::run(&case, Mode::Rig, &params).expect("the chain runs");
    let m = o.measured.as_ref().expect("measured");
    assert!(m.body_length_m.is_nan(), "{}", m.body_length_m);
    assert!(
        m.notes
            .iter()
            .any(|n| n.contains("point of shoulder not measured")),
        "{:?}",
        m.notes
    );
    let error = (m.withers_height_m - o.truth.withers_height) / o.truth.withers_height;
    assert!(error.abs() < 0.005, "withers {error}");
}

/// Walks past the camera above one side (`accuracy --cattle 6 --sheep 3 --seed
/// 20261224 --mode sequence`): the back is seen over its crest, and the ends, seen from
/// one side, have their vertices read on the crest's plane
/// (`measure::profile::symmetric_cap_vertex`). Body length 0.43 % (ellipsoids, 1 not
/// measured) and 1.14 % (loft) on these animals; 1.20 % and 2.88 % with the free
/// quadric, and 5 and 4 not measured while the girth section was placed behind the
/// walk's smeared leg column by its whole length (`LEG_COLUMN_MAX`).
#[test]
fn a_walk_past_one_camera_reads_the_ends_on_the_crest_plane() {
    let params = MeasureParams::default();
    for (trunk, length) in [(Trunk::Ellipsoids, 0.01), (Trunk::Loft, 0.014)] {
        let mut outcomes = Vec::new();
        for (species, n) in [(Species::Cattle, 6), (Species::Sheep, 3)] {
            for i in 0..n {
                let case = accuracy::case_of(species, trunk, 20_261_224, i);
                let walk = accuracy::Walk::of(&case);
                let s = accuracy::run_sequence(&case, &walk, &params, &Default::default())
                    .expect("the chain runs");
                outcomes.push(s.outcome);
            }
        }
        check(
            &outcomes,
            &[
                ("withers_height", 0.005, 0),
                ("hip_height", 0.005, 0),
                ("back_height", 0.005, 0),
                ("chest_depth", f64::NAN, 9),
                ("chest_width", f64::NAN, 9),
                ("rump_width", f64::NAN, 9),
                ("body_length", length, 2),
                ("heart_girth", f64::NAN, 9),
            ],
        );
        never_silently_wrong(&outcomes);
    }
}

#[test]
fn a_turned_and_moved_animal_measures_the_same() {
    let case = accuracy::case(Species::Cattle, 5, 0);
    let params = MeasureParams::default();
    let o = accuracy::run(&case, Mode::Rig, &params).expect("runs");
    let base = o.measured.expect("measured");
    // The same points, turned 140 degrees about the vertical and moved on the ground.
    let pts = &o.animal;
    let (s, c) = 140f32.to_radians().sin_cos();
    let moved: Vec<[f32; 3]> = pts
        .iter()
        .map(|p| [c * p[0] - s * p[1] + 3.0, s * p[0] + c * p[1] - 1.5, p[2]])
        .collect();
    let m = measure(&moved, Species::Cattle, &params).expect("measured");
    for (a, b) in [
        (base.withers_height_m, m.withers_height_m),
        (base.hip_height_m, m.hip_height_m),
        (base.heart_girth_m, m.heart_girth_m),
        (base.body_length_m, m.body_length_m),
        (base.chest_width_m, m.chest_width_m),
    ] {
        assert!((a - b).abs() / a < 0.005, "{a} vs {b}");
    }
}

#[test]
fn too_few_points_and_shapeless_clouds_are_errors() {
    let p = MeasureParams::default();
    let few = vec![[0.0f32, 0.0, 1.0]; 50];
    assert!(matches!(
        measure(&few, Species::Cattle, &p),
        Err(MeasureError::TooFewPoints { points: 50, .. })
    ));
    let nan = vec![[f32::NAN; 3]; 1000];
    assert!(matches!(
        measure(&nan, Species::Sheep, &p),
        Err(MeasureError::TooFewPoints { points: 0, .. })
    ));
    // A cube of points is not elongated.
    let cube: Vec<[f32; 3]> = (0..1000)
        .map(|k| {
            let (i, j, l) = (k % 10, (k / 10) % 10, k / 100);
            [i as f32 * 0.05, j as f32 * 0.05, 0.1 + l as f32 * 0.05]
        })
        .collect();
    let e = measure(&cube, Species::Cattle, &p).expect_err("no axis");
    assert!(e.to_string().contains("no body axis"), "{e}");
}
