//! `measure_bench`: times the measurement step alone (`measure::measure`) on the animal
//! clouds of single 176 x 132 frames (the O3D303's), as the `measurer` node gets them.
//!
//! The clouds are those of `accuracy --mode frame` (or `rig`: three cameras merged):
//! each case is rendered, filtered and segmented once, then its animal cluster is
//! measured `--runs` times. Printed: the cloud sizes, the median over the animals of
//! each animal's median time, the slowest animal's median, and the total.
//!
//! `--dump FILE` writes every measurement in full (`{:?}`, every float as it is), one
//! animal a line, so two builds can be compared for identical output; `-v` prints each
//! animal's points and median time.
//!
//! `measure_bench [--cattle N] [--sheep M] [--seed S] [--mode frame|rig] [--runs R]
//! [--dump FILE] [-v]`

use livestock_perception::accuracy::{self, Mode};
use livestock_perception::measure::{measure, MeasureParams, Species};
use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

const USAGE: &str = "measure_bench [--cattle N] [--sheep M] [--seed S] [--mode frame|rig] [--runs R] [--dump FILE] [-v]";

struct Options {
    cattle: u64,
    sheep: u64,
    seed: u64,
    mode: Mode,
    runs: usize,
    dump: Option<std::path::PathBuf>,
    verbose: bool,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        cattle: 10,
        sheep: 5,
        seed: 77,
        mode: Mode::Frame,
        runs: 21,
        dump: None,
        verbose: false,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value\n{USAGE}"));
        match a.as_str() {
            "--cattle" => o.cattle = value()?.parse().map_err(|e| format!("--cattle: {e}"))?,
            "--sheep" => o.sheep = value()?.parse().map_err(|e| format!("--sheep: {e}"))?,
            "--seed" => o.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--runs" => o.runs = value()?.parse().map_err(|e| format!("--runs: {e}"))?,
            "--mode" => o.mode = value()?.parse()?,
            "--dump" => o.dump = Some(value()?.into()),
            "-v" | "--verbose" => o.verbose = true,
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument '{other}'\n{USAGE}")),
        }
    }
    if o.runs == 0 || o.cattle + o.sheep == 0 {
        return Err(format!(
            "--runs and the number of animals must be > 0\n{USAGE}"
        ));
    }
    if o.mode == Mode::Sequence {
        return Err("--mode must be frame or rig".into());
    }
    Ok(o)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn run(o: &Options) -> Result<(), String> {
    let params = MeasureParams::default();
    let mut clouds = Vec::new();
    for (species, n) in [(Species::Cattle, o.cattle), (Species::Sheep, o.sheep)] {
        for i in 0..n {
            let case = accuracy::case(species, o.seed, i);
            let out = accuracy::run(&case, o.mode, &params)
                .map_err(|e| format!("{species} {i}: the chain failed: {e}"))?;
            clouds.push((species, i, out.animal));
        }
    }
    let mut dump = match &o.dump {
        Some(p) => Some(std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display()))?),
        None => None,
    };
    let mut per_animal = Vec::new();
    let mut sizes = Vec::new();
    let t_all = Instant::now();
    for (species, i, cloud) in &clouds {
        let mut times = Vec::with_capacity(o.runs);
        let mut last = None;
        for _ in 0..o.runs {
            let t0 = Instant::now();
            let m = measure(cloud, *species, &params);
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            last = Some(m);
        }
        if let (Some(f), Some(m)) = (dump.as_mut(), last) {
            writeln!(f, "{species} {i}: {m:?}").map_err(|e| e.to_string())?;
        }
        let mid = median(&mut times);
        if o.verbose {
            println!("{species} {i}: {} points, median {mid:.3} ms", cloud.len());
        }
        per_animal.push(mid);
        sizes.push(cloud.len() as f64);
    }
    let total = t_all.elapsed().as_secs_f64();
    let slowest = per_animal.iter().copied().fold(0.0, f64::max);
    println!(
        "measurement step, {} mode (176 x 132 frames), {} animals ({} cattle + {} sheep, seed {}), {} runs each",
        o.mode,
        clouds.len(),
        o.cattle,
        o.sheep,
        o.seed,
        o.runs
    );
    println!(
        "points per animal cloud: median {:.0}, max {:.0}",
        median(&mut sizes.clone()),
        sizes.iter().copied().fold(0.0, f64::max)
    );
    println!(
        "median {:.2} ms (median over the animals of each one's median), slowest animal {:.2} ms; {:.2} s in all",
        median(&mut per_animal),
        slowest,
        total
    );
    Ok(())
}

fn main() -> ExitCode {
    match options().and_then(|o| run(&o)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e}");
            ExitCode::FAILURE
        }
    }
}
