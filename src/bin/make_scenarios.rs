//! `make_scenarios`: writes the reproducible scenario bags of the simulated barn, with
//! ground truth, by running the camera driver's offline source in process.
//!
//! ```text
//! make_scenarios --output-dir DIR [--only NAME]... [--list]
//! ```
//!
//! Every bag is a function of this program alone (fixed seeds and stamps): running it
//! again writes the same bytes. A multi-camera scenario writes each camera on its own
//! namespace (`/barn/left/camera/points`, ...) and the rig's extrinsics next to the bag
//! as `NAME.extrinsics.yaml` (each camera's optical frame in the ground frame).

use livestock_perception::bag::{BagWriter, TopicHandle};
use livestock_perception::camera::driver;
use livestock_perception::node::{Outbox, Source};
use livestock_perception::params::{ParamOverride, ParamValue, Params};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;

/// One camera of a scenario: its namespace and its parameters.
struct Camera {
    namespace: &'static str,
    params: Vec<(&'static str, String)>,
}

/// A scenario: a bag of frames from one or more cameras.
struct Scenario {
    name: &'static str,
    summary: &'static str,
    /// Parameters every camera shares.
    common: Vec<(&'static str, String)>,
    cameras: Vec<Camera>,
}

fn p(name: &'static str, value: &str) -> (&'static str, String) {
    (name, value.to_string())
}

fn one(params: Vec<(&'static str, String)>) -> Vec<Camera> {
    vec![Camera {
        namespace: "/barn",
        params,
    }]
}

fn scenarios() -> Vec<Scenario> {
    vec![
        Scenario {
            name: "cow_walk",
            summary: "a cow walking past one camera at 1.2 m/s, 3 frames at 5 Hz",
            common: vec![
                p("species", "cattle"),
                p("seed", "1"),
                p("frames", "3"),
                p("rate_hz", "5.0"),
                p("animal.x", "-0.3"),
                p("animal.speed_mps", "1.2"),
                p("animal.variation", "0.04"),
            ],
            cameras: one(vec![]),
        },
        Scenario {
            name: "sheep",
            summary: "a ewe standing, head up, 2 frames",
            common: vec![
                p("species", "sheep"),
                p("seed", "2"),
                p("frames", "2"),
                p("rate_hz", "5.0"),
                p("animal.variation", "0.04"),
                p("animal.head_pitch_deg", "-10.0"),
                p("camera.position", "[0.0, -1.6, 0.8]"),
            ],
            cameras: one(vec![]),
        },
        Scenario {
            name: "calibration",
            summary: "spheres (r 0.15 m) and 0.3 m cubes at 1.5, 2.0, 2.5, 3.0 m, ToF ranges 13 % short (range_scale 0.87), 2 frames",
            common: vec![
                p("scene.layout", "calibration"),
                p("seed", "3"),
                p("frames", "2"),
                p("rate_hz", "5.0"),
                p("sensor.range_scale", "0.87"),
            ],
            cameras: one(vec![]),
        },
        Scenario {
            name: "rig3",
            summary: "a standing bull seen by three cameras (left, right, top), 4 frames each at 5 Hz",
            common: vec![
                p("species", "cattle"),
                p("animal.build", "bull"),
                p("animal.seed", "4"),
                p("animal.variation", "0.04"),
                p("frames", "4"),
                p("rate_hz", "5.0"),
            ],
            cameras: vec![
                Camera {
                    namespace: "/barn/left",
                    params: vec![
                        p("seed", "41"),
                        p("frame_id", "left_camera_optical_frame"),
                        p("camera.position", "[0.0, -2.4, 1.2]"),
                        p("camera.yaw_deg", "90.0"),
                    ],
                },
                Camera {
                    namespace: "/barn/right",
                    params: vec![
                        p("seed", "42"),
                        p("frame_id", "right_camera_optical_frame"),
                        p("camera.position", "[0.0, 1.9, 1.3]"),
                        p("camera.yaw_deg", "-90.0"),
                        p("camera.pitch_deg", "10.0"),
                    ],
                },
                Camera {
                    namespace: "/barn/top",
                    params: vec![
                        p("seed", "43"),
                        p("frame_id", "top_camera_optical_frame"),
                        p("camera.position", "[0.0, 0.0, 3.6]"),
                        p("camera.yaw_deg", "0.0"),
                        p("camera.pitch_deg", "90.0"),
                    ],
                },
            ],
        },
        Scenario {
            name: "loft_heifer",
            summary: "a heifer with the loft trunk, head turned 30 degrees to its left, legs apart, 2 frames",
            common: vec![
                p("species", "cattle"),
                p("seed", "6"),
                p("frames", "2"),
                p("rate_hz", "5.0"),
                p("animal.build", "heifer"),
                p("animal.trunk", "loft"),
                p("animal.variation", "0.04"),
                p("animal.head_yaw_deg", "30.0"),
                p("animal.leg_spread", "0.08"),
            ],
            cameras: one(vec![]),
        },
        Scenario {
            name: "cluttered_barn",
            summary: "a cow with a second cow, a person and a feed bin, 6 frames at 5 Hz",
            common: vec![
                p("species", "cattle"),
                p("seed", "5"),
                p("frames", "6"),
                p("rate_hz", "5.0"),
                p("animal.variation", "0.04"),
                p(
                    "scene.clutter",
                    "['second_animal', 'person', 'feed_bin']",
                ),
                p("camera.position", "[0.0, -3.0, 1.3]"),
            ],
            cameras: one(vec![]),
        },
    ]
}

/// The driver's parameters for one camera of a scenario.
fn params_of(s: &Scenario, cam: &Camera) -> Result<Params, String> {
    let overrides = s
        .common
        .iter()
        .chain(&cam.params)
        .map(|(name, value)| {
            Ok(ParamOverride {
                node: None,
                name: (*name).into(),
                value: ParamValue::parse(value).map_err(|e| format!("{name}: {e}"))?,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    let fqn = format!("{}/camera_driver", cam.namespace.trim_end_matches('/'));
    Params::resolve(
        &driver::info().params,
        &fqn,
        "camera_driver",
        &[],
        &overrides,
    )
    .map_err(|e| e.to_string())
}

/// The rig's extrinsics: each camera's optical frame in the ground frame.
fn extrinsics_yaml(s: &Scenario) -> Result<String, String> {
    let mut y = format!(
        "# {}: camera optical frames (x right, y down, z forward) in the ground frame\n\
         # (z up, floor z = 0). p_ground = rotation * p_optical + translation.\ncameras:\n",
        s.name
    );
    for cam in &s.cameras {
        let params = params_of(s, cam)?;
        let config = driver::sim_config(&params).map_err(|e| e.to_string())?;
        let (t, r) = (config.pose.position, config.pose.rotation);
        y.push_str(&format!(
            "  - namespace: {}\n    topic: {}/camera/points\n    frame_id: {}\n    parent_frame_id: {}\n    translation: [{}, {}, {}]\n    rotation: [{}, {}, {}, {}, {}, {}, {}, {}, {}]\n",
            cam.namespace,
            cam.namespace,
            params.string("frame_id").map_err(|e| e.to_string())?,
            driver::TRUTH_FRAME_ID,
            t.x, t.y, t.z,
            r[(0, 0)], r[(0, 1)], r[(0, 2)],
            r[(1, 0)], r[(1, 1)], r[(1, 2)],
            r[(2, 0)], r[(2, 1)], r[(2, 2)],
        ));
    }
    Ok(y)
}

/// Writes scenario `s` to `dir/NAME.mcap`; returns the number of messages.
fn write(s: &Scenario, dir: &Path) -> Result<usize, String> {
    let info = driver::info();
    let mut sources = Vec::new();
    for cam in &s.cameras {
        let params = params_of(s, cam)?;
        sources.push((
            cam.namespace,
            driver::build_offline(&params).map_err(|e| e.to_string())?,
        ));
    }
    let path = dir.join(format!("{}.mcap", s.name));
    let mut bag = BagWriter::create(&path).map_err(|e| e.to_string())?;
    let mut handles: BTreeMap<String, TopicHandle> = BTreeMap::new();
    let mut written = 0;
    let mut out = Outbox::default();
    loop {
        let mut any = false;
        for (i, (ns, source)) in sources.iter_mut().enumerate() {
            if !source.next_frame(&mut out)? {
                continue;
            }
            any = true;
            for item in out.drain() {
                // One truth for the rig: the animal is the same in every view.
                let topic = match item.key {
                    // The extrinsics go beside the bag (NAME.extrinsics.yaml), so the
                    // committed bags keep their bytes.
                    driver::TF_STATIC => continue,
                    driver::TRUTH if i > 0 => continue,
                    driver::TRUTH => "/barn/truth/body_size".to_string(),
                    _ => format!("{ns}/camera/points"),
                };
                let port = info
                    .outputs
                    .iter()
                    .find(|p| p.key == item.key)
                    .ok_or_else(|| format!("no port {}", item.key))?;
                let handle = match handles.get(&topic) {
                    Some(h) => *h,
                    None => {
                        let h = bag
                            .add_topic(&topic, port.type_name, &port.qos)
                            .map_err(|e| e.to_string())?;
                        handles.insert(topic.clone(), h);
                        h
                    }
                };
                let t = u64::try_from(item.stamp_ns).unwrap_or(0);
                bag.write_raw(handle, t, t, &item.payload)
                    .map_err(|e| e.to_string())?;
                written += 1;
            }
        }
        if !any {
            break;
        }
    }
    bag.finish().map_err(|e| e.to_string())?;
    if s.cameras.len() > 1 {
        let yaml = extrinsics_yaml(s)?;
        std::fs::write(dir.join(format!("{}.extrinsics.yaml", s.name)), yaml)
            .map_err(|e| e.to_string())?;
    }
    Ok(written)
}

const USAGE: &str = "usage: make_scenarios --output-dir DIR [--only NAME]... | --list";

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let (mut dir, mut only) = (None, Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--output-dir" | "-o" => dir = args.next(),
            "--only" => match args.next() {
                Some(n) => only.push(n),
                None => {
                    eprintln!("Error: --only needs a scenario name\n{USAGE}");
                    return ExitCode::from(2);
                }
            },
            "--list" => {
                for s in scenarios() {
                    println!("{:<16} {}", s.name, s.summary);
                }
                return ExitCode::SUCCESS;
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                for s in scenarios() {
                    println!("  {:<16} {}", s.name, s.summary);
                }
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("Error: unknown argument '{other}'\n{USAGE}");
                return ExitCode::from(2);
            }
        }
    }
    let Some(dir) = dir else {
        eprintln!("Error: --output-dir is required\n{USAGE}");
        return ExitCode::from(2);
    };
    let all = scenarios();
    if let Some(bad) = only
        .iter()
        .find(|n| !all.iter().any(|s| s.name == n.as_str()))
    {
        eprintln!("Error: no scenario '{bad}' (see --list)");
        return ExitCode::from(2);
    }
    let dir = Path::new(&dir);
    if let Err(e) = std::fs::create_dir_all(dir) {
        eprintln!("Error: cannot create {}: {e}", dir.display());
        return ExitCode::FAILURE;
    }
    for s in all
        .iter()
        .filter(|s| only.is_empty() || only.iter().any(|n| n == s.name))
    {
        match write(s, dir) {
            Ok(n) => println!("{}: {n} messages -> {}.mcap", s.name, s.name),
            Err(e) => {
                eprintln!("Error: scenario {}: {e}", s.name);
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}
