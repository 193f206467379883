//! `calibrate`: fits the range correction `r_true = f(r_measured)` from a bag of
//! calibration frames (spheres and cubes at known places) and writes it for the filter's
//! `range_correction` stage.
//!
//! ```text
//! calibrate --input BAG --output range_correction.yaml [--ros-args -p targets_file:=T.yaml -p degree:=2 ...]
//! ```
//!
//! Reads the PointCloud2 frames on `camera/points` (in the default namespace /barn; remap
//! with `-r __ns:=/barn/left` or `-r camera/points:=/other`), finds the targets the
//! target description (`targets_file`) lists, fits the polynomial and writes the file
//! with the coefficients, the residual of each target and the fit's RMS; a summary goes to
//! stdout. See `livestock_perception::calibrate` for the method and the file formats.

use livestock_perception::bag::BagReader;
use livestock_perception::calibrate::{calibrate, param_specs, CalibrateParams, Targets};
use livestock_perception::cloud::Cloud;
use livestock_perception::msg::{PointCloud2, RosMessage};
use livestock_perception::node::{qos, Mode, NodeInfo, Port, Setup, StartError};
use std::path::Path;
use std::process::ExitCode;

fn info() -> NodeInfo {
    NodeInfo {
        name: "calibrate",
        summary: "fits the range correction r_true = f(r_measured) from calibration targets at known places",
        params: param_specs(),
        inputs: vec![Port {
            key: "input",
            topic: "camera/points",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_IN,
            description: "calibration frames (camera optical frame), read from the --input bag",
        }],
        outputs: vec![],
    }
}

fn read_frames(bag: &Path, topic: &str, max_frames: usize) -> Result<Vec<Cloud>, String> {
    let reader = BagReader::open(bag).map_err(|e| format!("{}: {e}", bag.display()))?;
    let mut frames = Vec::new();
    let mut others = std::collections::BTreeSet::new();
    for item in reader {
        let m = item.map_err(|e| format!("{}: {e}", bag.display()))?;
        if m.topic() != topic {
            others.insert(format!("{} ({})", m.topic(), m.type_name()));
            continue;
        }
        frames.push(
            m.decode_cloud()
                .map_err(|e| format!("{}: {e}", bag.display()))?,
        );
        if max_frames > 0 && frames.len() >= max_frames {
            break;
        }
    }
    if frames.is_empty() {
        let seen: Vec<String> = others.into_iter().collect();
        return Err(format!(
            "{}: no PointCloud2 on {topic} (topics in the bag: {}); remap with -r camera/points:=TOPIC or -r __ns:=NS",
            bag.display(),
            if seen.is_empty() { "none".into() } else { seen.join(", ") }
        ));
    }
    Ok(frames)
}

fn run(setup: &Setup) -> Result<(), String> {
    let Mode::Offline {
        input: Some(input),
        output,
    } = &setup.mode
    else {
        return Err("calibrate works on a bag: calibrate --input BAG --output range_correction.yaml (see --help)".into());
    };
    let p = &setup.params;
    let params = CalibrateParams::from_params(p).map_err(|e| e.to_string())?;
    let targets_file = p.string("targets_file").map_err(|e| e.to_string())?;
    let targets = Targets::read(Path::new(targets_file)).map_err(|e| e.to_string())?;
    let topic = setup.topic("input").unwrap_or("/barn/camera/points");
    let max_frames = p.usize("max_frames").map_err(|e| e.to_string())?;
    let frames = read_frames(input, topic, max_frames)?;
    let cal = calibrate(&frames, &targets, &params).map_err(|e| e.to_string())?;
    let source = format!(
        "{} topic {topic}, {} frame(s); targets {targets_file}",
        input.display(),
        frames.len()
    );
    let text = cal.to_yaml(&source);
    std::fs::write(output, &text).map_err(|e| format!("{}: {e}", output.display()))?;
    let f = &cal.correction;
    println!(
        "range correction: r_true = {}  (degree {}, {} frame(s))",
        f.polynomial_text(),
        cal.degree,
        cal.frames
    );
    println!(
        "{:<16} {:>6} {:>8} {:>10} {:>10} {:>8} {:>11} {:>9}",
        "target", "kind", "frames", "true m", "measured", "raw %", "corrected", "resid %"
    );
    for t in &cal.targets {
        if t.found() {
            println!(
                "{:<16} {:>6} {:>8} {:>10.4} {:>10.4} {:>8.2} {:>11.4} {:>9.3}",
                t.name,
                t.kind,
                t.measurements.len(),
                t.true_range_m(),
                t.measured_range_m(),
                100.0 * (t.measured_range_m() - t.true_range_m()) / t.true_range_m(),
                t.corrected_range_m(f),
                t.residual_percent(f)
            );
        } else {
            let why = t.missed.first().map_or("", |(_, s)| s.as_str());
            println!("{:<16} {:>6} not found: {why}", t.name, t.kind);
        }
    }
    println!(
        "fit RMS {:.2} mm ({:.3} %), max {:.3} %; before correction RMS {:.2} %; wrote {}",
        1000.0 * cal.rms_m,
        cal.rms_percent,
        cal.max_abs_percent,
        cal.raw_rms_percent,
        output.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let setup = match Setup::resolve(info(), argv, std::env::var("ROS_DOMAIN_ID").ok()) {
        Ok(s) => s,
        Err(StartError::Help(text)) => {
            // The runtime's usage lines are a node's; calibrate only works on a bag.
            let rest = text.find("ROS arguments:").map_or("", |i| &text[i..]);
            print!(
                "calibrate: fits the range correction r_true = f(r_measured) from calibration targets at known places\n\nUsage:\n  calibrate --input BAG --output range_correction.yaml [--ros-args -p targets_file:=T.yaml ...]\n\n{rest}"
            );
            return ExitCode::SUCCESS;
        }
        Err(e @ (StartError::Usage(_) | StartError::Args(_))) => {
            eprintln!("Error: {e}");
            return ExitCode::from(2);
        }
        Err(e) => {
            eprintln!("Error: {e}");
            return ExitCode::FAILURE;
        }
    };
    match run(&setup) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e}");
            ExitCode::FAILURE
        }
    }
}
