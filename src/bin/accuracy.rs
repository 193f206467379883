//! `accuracy`: the measurer against the simulator's exact truth.
//!
//! `accuracy --cattle N --sheep M --seed S [--mode frame|rig] [--verbose]
//! [--ros-args -p measure.x:=v ...]` generates N cattle and M sheep (builds, sizes,
//! postures and noise drawn from S), runs the real chain on each (simulated ToF frames
//! -> filter -> segmenter -> measurer, in process; see `livestock_perception::accuracy`)
//! and prints, per dimension, the mean and maximum relative error against the truth, the
//! bias, how many animals it was not measured on, and the measurement time per animal.

use livestock_perception::accuracy::{self, stats, Mode, Outcome};
use livestock_perception::measure::{param_specs, MeasureParams};
use livestock_perception::node::args;
use livestock_perception::params::Params;
use livestock_perception::species::Species;
use std::process::ExitCode;

struct Options {
    cattle: u64,
    sheep: u64,
    seed: u64,
    mode: Mode,
    verbose: bool,
    params: MeasureParams,
}

const USAGE: &str = "usage: accuracy --cattle N --sheep M --seed S [--mode frame|rig] [--verbose] [--ros-args -p measure.NAME:=VALUE ...]";

fn options() -> Result<Options, String> {
    let cl = args::parse(std::env::args().skip(1)).map_err(|e| e.to_string())?;
    let mut o = Options {
        cattle: 0,
        sheep: 0,
        seed: 1,
        mode: Mode::Rig,
        verbose: false,
        params: MeasureParams::default(),
    };
    let mut it = cl.args.into_iter();
    while let Some(a) = it.next() {
        let mut value = |what: &str| it.next().ok_or(format!("{a} needs {what}"));
        let number = |v: String| {
            v.parse::<u64>()
                .map_err(|_| format!("{a}: '{v}' is not a whole number"))
        };
        match a.as_str() {
            "--cattle" => o.cattle = number(value("a count")?)?,
            "--sheep" => o.sheep = number(value("a count")?)?,
            "--seed" => o.seed = number(value("a seed")?)?,
            "--mode" => o.mode = value("frame or rig")?.parse()?,
            "--verbose" | "-v" => o.verbose = true,
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument '{other}'\n{USAGE}")),
        }
    }
    if o.cattle + o.sheep == 0 {
        return Err(format!(
            "nothing to measure: give --cattle and/or --sheep\n{USAGE}"
        ));
    }
    let params = Params::resolve(&param_specs(), "/accuracy", "accuracy", &[], &cl.ros.params)
        .map_err(|e| e.to_string())?;
    o.params = MeasureParams::from_params(&params).map_err(|e| e.to_string())?;
    Ok(o)
}

fn main() -> ExitCode {
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("Error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut outcomes: Vec<Outcome> = Vec::new();
    for (species, n) in [(Species::Cattle, o.cattle), (Species::Sheep, o.sheep)] {
        for i in 0..n {
            let case = accuracy::case(species, o.seed, i);
            match accuracy::run(&case, o.mode, &o.params) {
                Ok(out) => {
                    if o.verbose {
                        print_case(i, &out);
                    }
                    outcomes.push(out);
                }
                Err(e) => {
                    eprintln!(
                        "Error: {species} {i} ({}): the chain failed: {e}",
                        case.build
                    );
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    println!(
        "accuracy: {} cattle + {} sheep, seed {}, mode {}",
        o.cattle, o.sheep, o.seed, o.mode
    );
    for (title, keep) in [
        ("all", None),
        ("cattle", Some(Species::Cattle)),
        ("sheep", Some(Species::Sheep)),
    ] {
        let sel: Vec<Outcome> = outcomes
            .iter()
            .filter(|x| keep.is_none_or(|s| x.case.species == s))
            .cloned()
            .collect();
        if sel.is_empty() || (keep.is_some() && sel.len() == outcomes.len()) {
            continue;
        }
        println!("\n{title} ({} animals)", sel.len());
        println!("| dimension | mean rel. error | max rel. error | bias | not measured |");
        println!("|---|---|---|---|---|");
        for d in stats(&sel) {
            println!(
                "| {} | {:.2}% | {:.2}% | {:+.2}% | {} |",
                d.name,
                100.0 * d.mean_abs(),
                100.0 * d.max_abs(),
                100.0 * d.bias(),
                d.missing
            );
        }
    }
    let mut ms: Vec<f64> = outcomes.iter().map(|x| x.measure_ms).collect();
    ms.sort_by(f64::total_cmp);
    let failed = outcomes.iter().filter(|x| x.measured.is_err()).count();
    println!(
        "\nmeasurement step: median {:.2} ms, max {:.2} ms per animal; {} of {} animals not measured at all",
        ms[ms.len() / 2],
        ms[ms.len() - 1],
        failed,
        outcomes.len()
    );
    ExitCode::SUCCESS
}

fn print_case(i: u64, o: &Outcome) {
    let c = &o.case;
    print!(
        "{} {i} {} pitch {:.0} spread {:.2} yaw {:.1}:",
        c.species, c.build, c.dims.head_pitch_deg, c.dims.leg_spread, c.placement.yaw_deg
    );
    match &o.measured {
        Ok(m) => {
            for (name, t, v) in accuracy::pairs(&o.truth, m) {
                print!(" {name} {:+.2}%", 100.0 * (v / t - 1.0));
            }
            println!(" conf {:.2} axis {:?}", m.confidence, m.axis);
            if std::env::var_os("ACCURACY_LANDMARKS").is_some() {
                let t = &o.truth;
                let lm = &m.landmarks;
                for (name, truth, got) in [
                    ("withers", t.withers, &lm.withers),
                    ("hip", t.hip, &lm.hip),
                    ("back", t.back, &lm.back),
                    ("shoulder", t.shoulder_point, &lm.shoulder_point),
                    ("pin", t.pin_bone, &lm.pin_bone),
                ] {
                    let g = got.as_ref().map(|l| l.position);
                    println!(
                        "    {name}: truth [{:.3} {:.3} {:.3}] got {:?}",
                        truth.x,
                        truth.y,
                        truth.z,
                        g.map(|p| [
                            (p[0] * 1e3).round() / 1e3,
                            (p[1] * 1e3).round() / 1e3,
                            (p[2] * 1e3).round() / 1e3
                        ])
                    );
                }
                println!(
                    "    truth chest floor z {:.3}, got {:?}",
                    t.withers_height - t.chest_depth,
                    lm.chest_floor.as_ref().map(|l| l.position)
                );
            }
            for n in &m.notes {
                println!("    note: {n}");
            }
        }
        Err(e) => println!(" FAILED: {e}"),
    }
}
