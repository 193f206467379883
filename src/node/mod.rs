//! The node runtime every node binary uses: ROS 2 command line, parameters, names, QoS
//! presets, logging, clean shutdown, and the two ways a node runs:
//!
//! - on DDS ([`dds`], feature `dds`): subscribe, process, publish, until Ctrl-C/SIGTERM;
//! - offline (`--input IN --output OUT`): the same processing over files or bags.
//!
//! A node is a [`NodeInfo`] (its name, parameters, input and output ports) plus a
//! [`Processor`] (one cloud in, messages out), a [`MultiProcessor`] (several input
//! topics, clouds or transforms, each message handed over with the index of its input)
//! or a [`Source`] (frames out at a rate), built from its resolved [`params::Params`].
//! Only this module talks to `ros2_client`.

pub mod args;
#[cfg(feature = "dds")]
pub mod bag_commands;
#[cfg(feature = "dds")]
pub mod bridge;
#[cfg(feature = "dds")]
pub mod dds;
pub mod log;
pub mod offline;
#[cfg(feature = "dds")]
pub mod param_services;
pub use crate::params;

use crate::bag::Qos;
use crate::cloud::Cloud;
use crate::msg::point_cloud2::{cloud_to_cdr, PointCloud2Error};
use crate::msg::{to_cdr, CdrError, PointCloud2, RosMessage, TfMessage};
use args::{ArgsError, CommandLine, LogLevel, Remap};
use log::Logger;
use params::{ParamError, ParamSpec, Params, ParamsFile};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::Duration;
use thiserror::Error;

/// The namespace a node runs in when no `-r __ns:=` is given, so that the default topics
/// are the documented `/barn/...` ones.
pub const DEFAULT_NAMESPACE: &str = "/barn";

/// The runtime's own parameter of every node that publishes: before its first message a
/// node waits up to this many seconds for a matched reader on its first output port (0:
/// do not wait). A processor subscribes to its input only after that wait (bounded by half
/// this time), so a chain started at once fills from its far end: the camera publishes
/// when the filter listens, and the filter listens when the segmenter does. A finite run
/// (`frames:=N`) thus delivers all N frames to readers that started with it.
pub const WAIT_FOR_READERS: &str = "wait_for_readers";

/// Default of [`WAIT_FOR_READERS`], seconds.
pub const DEFAULT_WAIT_FOR_READERS_S: f64 = 5.0;

/// Longest accepted [`WAIT_FOR_READERS`], seconds.
pub const MAX_WAIT_FOR_READERS_S: f64 = 3600.0;

/// `info` with the runtime's parameters added ([`WAIT_FOR_READERS`] for a node with an
/// output port), unless the node declares them itself.
pub fn with_runtime_params(mut info: NodeInfo) -> NodeInfo {
    if !info.outputs.is_empty() && !info.params.iter().any(|p| p.name == WAIT_FOR_READERS) {
        info.params.push(
            ParamSpec::new(
                WAIT_FOR_READERS,
                params::ParamValue::Double(DEFAULT_WAIT_FOR_READERS_S),
                "before the first message, wait up to this long for a reader on the first output, s (0: do not wait)",
            )
            .double_range(0.0, MAX_WAIT_FOR_READERS_S),
        );
    }
    info
}

/// QoS presets (see the README's "QoS" table).
pub mod qos {
    use crate::bag::{Durability, History, Qos, Reliability};

    /// Cloud publishers: reliable, keep last 2 (large samples; a slow reader must not
    /// stall the writer for long), volatile.
    pub const CLOUD_OUT: Qos = Qos {
        history: History::KeepLast,
        depth: 2,
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
    };

    /// Cloud subscriptions: best effort, keep last 2 (matches reliable and best-effort
    /// writers alike; a node always works on the newest frames).
    pub const CLOUD_IN: Qos = Qos {
        history: History::KeepLast,
        depth: 2,
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
    };

    /// Static transforms out (`/tf_static`): reliable, transient local, keep last 1, as
    /// tf2's `StaticTransformBroadcaster` (each node publishes its own frames once).
    pub const TF_STATIC_OUT: Qos = Qos {
        history: History::KeepLast,
        depth: 1,
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
    };

    /// Static transforms in: reliable, transient local, keep last 100, as tf2's
    /// `TransformListener` subscribes (every broadcaster's latest reaches a late joiner).
    pub const TF_STATIC_IN: Qos = Qos {
        history: History::KeepLast,
        depth: 100,
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
    };

    /// Measurements (BodySize, ground plane, truth): reliable, transient local, keep last
    /// 10, so a late `ros2 topic echo` still gets the latest.
    pub const MEASUREMENT: Qos = Qos {
        history: History::KeepLast,
        depth: 10,
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
    };
}

/// One topic a node reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Port {
    /// How the node's code names the port.
    pub key: &'static str,
    /// The default topic name, relative to the node's namespace.
    pub topic: &'static str,
    /// Full ROS type name (`sensor_msgs/msg/PointCloud2`).
    pub type_name: &'static str,
    pub qos: Qos,
    pub description: &'static str,
}

/// What a node binary declares about itself.
#[derive(Debug, Clone)]
pub struct NodeInfo {
    /// Default node name.
    pub name: &'static str,
    /// One line for `--help`.
    pub summary: &'static str,
    pub params: Vec<ParamSpec>,
    /// A [`Processor`]'s one input (a PointCloud2); a [`Source`] has none; a
    /// [`MultiProcessor`] lists its default ones here (for `--help` and offline runs)
    /// and its actual topics in [`MultiProcessor::inputs`].
    pub inputs: Vec<Port>,
    pub outputs: Vec<Port>,
}

/// How a node runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mode {
    /// On DDS, until shut down.
    Dds,
    /// Over files: input (none for a source) and output, cloud files or MCAP bags.
    Offline {
        input: Option<PathBuf>,
        output: PathBuf,
    },
}

/// Everything resolved at start-up.
#[derive(Debug, Clone)]
pub struct Setup {
    pub info: NodeInfo,
    pub name: String,
    pub namespace: String,
    /// Fully qualified node name (`/barn/filter`).
    pub fqn: String,
    pub params: Params,
    /// Resolved (absolute, remapped) topic of each port, by key.
    pub topics: BTreeMap<&'static str, String>,
    pub remaps: Vec<Remap>,
    pub log: Logger,
    pub domain_id: u16,
    pub rosout: bool,
    pub mode: Mode,
}

/// Why a node could not start.
#[derive(Debug, Error)]
pub enum StartError {
    #[error(transparent)]
    Args(#[from] ArgsError),
    #[error(transparent)]
    Params(#[from] ParamError),
    #[error("{0}")]
    Usage(String),
    #[error("ROS_DOMAIN_ID '{0}' is not a domain id (0 to 232)")]
    DomainId(String),
    /// `--help` was asked for: the text to print.
    #[error("{0}")]
    Help(String),
}

impl Setup {
    /// Resolves the command line (without the program name) and `ROS_DOMAIN_ID`.
    pub fn resolve(
        info: NodeInfo,
        argv: Vec<String>,
        domain_id_env: Option<String>,
    ) -> Result<Setup, StartError> {
        let info = with_runtime_params(info);
        let CommandLine { ros, args } = args::parse(argv)?;
        let mut input = None;
        let mut output = None;
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "-h" | "--help" => return Err(StartError::Help(help(&info))),
                "--input" | "-i" => {
                    input = Some(PathBuf::from(it.next().ok_or_else(|| {
                        StartError::Usage(format!("{a} needs a file (cloud file or .mcap bag)"))
                    })?))
                }
                "--output" | "-o" => {
                    output = Some(PathBuf::from(it.next().ok_or_else(|| {
                        StartError::Usage(format!("{a} needs a file (cloud file or .mcap bag)"))
                    })?))
                }
                other => {
                    return Err(StartError::Usage(format!(
                        "unknown argument '{other}' (ROS arguments go after --ros-args; see --help)"
                    )))
                }
            }
        }
        let mode = match (input, output) {
            (None, None) => Mode::Dds,
            (input, Some(output)) => {
                if input.is_none() && !info.inputs.is_empty() {
                    return Err(StartError::Usage(
                        "--output needs --input for this node".into(),
                    ));
                }
                if input.is_some() && info.inputs.is_empty() {
                    return Err(StartError::Usage(format!(
                        "{} takes no --input (it is a source)",
                        info.name
                    )));
                }
                Mode::Offline { input, output }
            }
            (Some(_), None) => {
                return Err(StartError::Usage("--input needs --output".into()));
            }
        };

        Setup::from_ros(info, ros, mode, domain_id_env)
    }

    /// Resolves an already parsed ROS command line (for tools with their own arguments).
    pub fn from_ros(
        info: NodeInfo,
        ros: args::RosArgs,
        mode: Mode,
        domain_id_env: Option<String>,
    ) -> Result<Setup, StartError> {
        let info = with_runtime_params(info);
        let name = ros
            .node_name
            .clone()
            .unwrap_or_else(|| info.name.to_string());
        let namespace = ros
            .namespace
            .clone()
            .unwrap_or_else(|| DEFAULT_NAMESPACE.to_string());
        let namespace = if namespace.len() > 1 {
            namespace.trim_end_matches('/').to_string()
        } else {
            namespace
        };
        let fqn = if namespace == "/" {
            format!("/{name}")
        } else {
            format!("{namespace}/{name}")
        };
        let files = ros
            .params_files
            .iter()
            .map(|p| ParamsFile::read(p))
            .collect::<Result<Vec<_>, _>>()?;
        let params = Params::resolve(&info.params, &fqn, &name, &files, &ros.params)?;
        params.check_ranges()?;
        let mut topics = BTreeMap::new();
        for port in info.inputs.iter().chain(&info.outputs) {
            topics.insert(
                port.key,
                args::resolve_topic(port.topic, &namespace, &name, &ros.remaps)?,
            );
        }
        let domain_id = match domain_id_env.as_deref().map(str::trim) {
            None | Some("") => 0,
            Some(text) => text
                .parse::<u16>()
                .ok()
                .filter(|d| *d <= 232)
                .ok_or_else(|| StartError::DomainId(text.into()))?,
        };
        let level = ros.log_level.unwrap_or(LogLevel::Info);
        let log = Logger::new(&fqn, level, ros.stdout_logs.unwrap_or(true));
        Ok(Setup {
            info,
            name,
            namespace,
            fqn,
            params,
            topics,
            remaps: ros.remaps,
            log,
            domain_id,
            rosout: ros.rosout_logs.unwrap_or(true),
            mode,
        })
    }

    /// The resolved (absolute, remapped) name of a multi-input node's input topic.
    pub fn resolve_input(&self, input: &InputTopic) -> Result<String, ArgsError> {
        args::resolve_topic(&input.topic, &self.namespace, &self.name, &self.remaps)
    }

    /// The resolved topic of a port.
    pub fn topic(&self, key: &str) -> Option<&str> {
        self.topics.get(key).map(String::as_str)
    }

    /// How long to wait for a reader before the first message ([`WAIT_FOR_READERS`]);
    /// `None` when the node does not wait.
    pub fn wait_for_readers(&self) -> Option<Duration> {
        match self.params.f64(WAIT_FOR_READERS) {
            Ok(s) if s > 0.0 && s.is_finite() => Some(Duration::from_secs_f64(s)),
            _ => None,
        }
    }

    fn port(&self, key: &str) -> Option<&Port> {
        self.info
            .inputs
            .iter()
            .chain(&self.info.outputs)
            .find(|p| p.key == key)
    }
}

/// The `--help` text of a node: usage, ports and parameters with defaults.
pub fn help(info: &NodeInfo) -> String {
    let mut s = format!(
        "{name}: {summary}\n\nUsage:\n  {name} [--ros-args ...]                     run on DDS\n",
        name = info.name,
        summary = info.summary
    );
    if info.inputs.is_empty() {
        s.push_str(&format!(
            "  {} --output OUT [--ros-args ...]        write frames to OUT (.mcap, or a cloud file)\n",
            info.name
        ));
    } else {
        s.push_str(&format!(
            "  {} --input IN --output OUT [--ros-args ...]\n      offline: IN and OUT are cloud files (.pcd .ply .txt) or .mcap bags\n",
            info.name
        ));
    }
    s.push_str(
        "\nROS arguments: -r __ns:=/ns  -r __node:=name  -r from:=to  -p name:=value\n               --params-file f.yaml  --log-level debug|info|warn|error\n",
    );
    s.push_str(&format!(
        "Default namespace: {DEFAULT_NAMESPACE}. ROS_DOMAIN_ID selects the DDS domain.\n"
    ));
    let ports = |title: &str, ports: &[Port], s: &mut String| {
        if !ports.is_empty() {
            s.push_str(&format!("\n{title}:\n"));
            for p in ports {
                s.push_str(&format!(
                    "  {:<28} {:<34} {}\n",
                    p.topic, p.type_name, p.description
                ));
            }
        }
    };
    ports("Subscribes", &info.inputs, &mut s);
    ports("Publishes", &info.outputs, &mut s);
    if !info.params.is_empty() {
        s.push_str("\nParameters (name, default, meaning):\n");
        for p in &info.params {
            s.push_str(&format!(
                "  {:<34} {:<22} {}\n",
                p.name,
                p.default.to_string(),
                p.description
            ));
        }
    }
    s
}

/// A message a node sends: the port it goes out on and its CDR payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outgoing {
    pub key: &'static str,
    pub type_name: &'static str,
    /// Header stamp of the message, nanoseconds (used as log time offline).
    pub stamp_ns: i64,
    /// Number of points, for a cloud.
    pub points: Option<usize>,
    pub payload: Vec<u8>,
}

/// Messages produced by one step of a node.
#[derive(Debug, Default)]
pub struct Outbox {
    items: Vec<Outgoing>,
}

/// Why a message could not be queued.
#[derive(Debug, Error)]
pub enum OutboxError {
    #[error(transparent)]
    Cloud(#[from] PointCloud2Error),
    #[error(transparent)]
    Cdr(#[from] CdrError),
}

impl Outbox {
    /// Queues a cloud as a PointCloud2.
    pub fn cloud(&mut self, key: &'static str, cloud: &Cloud) -> Result<(), OutboxError> {
        self.items.push(Outgoing {
            key,
            type_name: PointCloud2::TYPE_NAME,
            stamp_ns: cloud.stamp_ns,
            points: Some(cloud.len()),
            payload: cloud_to_cdr(cloud)?,
        });
        Ok(())
    }

    /// Queues any message.
    pub fn message<T: RosMessage>(
        &mut self,
        key: &'static str,
        stamp_ns: i64,
        msg: &T,
    ) -> Result<(), OutboxError> {
        self.items.push(Outgoing {
            key,
            type_name: T::TYPE_NAME,
            stamp_ns,
            points: None,
            payload: to_cdr(msg)?,
        });
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// The queued messages.
    pub fn items(&self) -> &[Outgoing] {
        &self.items
    }

    pub fn drain(&mut self) -> std::vec::Drain<'_, Outgoing> {
        self.items.drain(..)
    }
}

/// A node that turns each input cloud into messages.
pub trait Processor: 'static {
    /// Processes one cloud. An `Err` is logged once and the cloud dropped; the node
    /// goes on with the next.
    fn process(&mut self, cloud: Cloud, out: &mut Outbox) -> Result<(), String>;

    /// Called once when an offline input ends, for what the worker still holds (a
    /// stitcher's model under way). Default: nothing.
    fn finish(&mut self, _out: &mut Outbox) -> Result<(), String> {
        Ok(())
    }
}

/// One input topic of a [`MultiProcessor`].
#[derive(Debug, Clone, PartialEq)]
pub struct InputTopic {
    /// The topic name, relative to the node's namespace or absolute (`-r` remaps it).
    pub topic: String,
    /// [`PointCloud2::TYPE_NAME`] or [`TfMessage::TYPE_NAME`].
    pub type_name: &'static str,
    pub qos: Qos,
}

impl InputTopic {
    /// A PointCloud2 input with the cloud subscription QoS.
    pub fn cloud(topic: impl Into<String>) -> InputTopic {
        InputTopic {
            topic: topic.into(),
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_IN,
        }
    }

    /// The `/tf_static` input (transient local: every broadcaster's latest transforms).
    pub fn tf_static() -> InputTopic {
        InputTopic {
            topic: crate::msg::TF_STATIC_TOPIC.into(),
            type_name: TfMessage::TYPE_NAME,
            qos: qos::TF_STATIC_IN,
        }
    }
}

/// The message types a [`MultiProcessor`] input can carry.
pub const MULTI_INPUT_TYPES: [&str; 2] = [PointCloud2::TYPE_NAME, TfMessage::TYPE_NAME];

/// A message received by a [`MultiProcessor`].
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    Cloud(Cloud),
    Transforms(TfMessage),
}

/// A node with several inputs (a rig of cameras, clouds plus `/tf_static`): each message
/// is handed over with the index of its input in [`MultiProcessor::inputs`]. On DDS one
/// subscription per input; offline, the messages of every input topic of one bag in
/// file order.
pub trait MultiProcessor: 'static {
    /// The topics read, in order. Fixed when the node starts (a parameter change that
    /// alters them is refused until a restart).
    fn inputs(&self) -> Vec<InputTopic>;

    /// Processes one message of input `input`. An `Err` is logged and the message
    /// dropped; the node goes on with the next.
    fn process(&mut self, input: usize, message: Incoming, out: &mut Outbox) -> Result<(), String>;

    /// Called once when an offline input ends. Default: nothing.
    fn finish(&mut self, _out: &mut Outbox) -> Result<(), String> {
        Ok(())
    }
}

/// The inputs of a multi-input worker, checked: at least one, each of a type the
/// runtime delivers.
pub fn checked_inputs<P: MultiProcessor>(worker: &P) -> Result<Vec<InputTopic>, String> {
    let inputs = worker.inputs();
    if inputs.is_empty() {
        return Err("the node has no input topic".into());
    }
    if let Some(bad) = inputs
        .iter()
        .find(|i| !MULTI_INPUT_TYPES.contains(&i.type_name))
    {
        return Err(format!(
            "input {} has type {}, not one of {}",
            bad.topic,
            bad.type_name,
            MULTI_INPUT_TYPES.join(", ")
        ));
    }
    Ok(inputs)
}

/// A node that produces frames by itself (a camera driver).
pub trait Source: 'static {
    /// Produces the next frame. `Ok(false)` when the source is exhausted.
    fn next_frame(&mut self, out: &mut Outbox) -> Result<bool, String>;
    /// Time between frames on DDS.
    fn period(&self) -> Duration;
}

/// Builds a node's worker from its parameters (again whenever `ros2 param set` changes
/// one); a bad value is an error naming the parameter.
pub type Build<T> = fn(&Params) -> Result<T, ParamError>;

/// Process-wide shutdown on Ctrl-C or SIGTERM.
#[derive(Debug, Default)]
pub struct Shutdown {
    stopped: Mutex<bool>,
    wake: Condvar,
}

impl Shutdown {
    /// The process's shutdown flag; the first call installs the signal handler.
    pub fn global() -> Arc<Shutdown> {
        static GLOBAL: OnceLock<Arc<Shutdown>> = OnceLock::new();
        GLOBAL
            .get_or_init(|| {
                let s = Arc::new(Shutdown::default());
                let handler = s.clone();
                // A second handler cannot be installed; the node then stops only when
                // killed, which is what it would do without one.
                let _ = ctrlc::set_handler(move || handler.stop());
                s
            })
            .clone()
    }

    pub fn stop(&self) {
        if let Ok(mut s) = self.stopped.lock() {
            *s = true;
        }
        self.wake.notify_all();
    }

    pub fn is_stopped(&self) -> bool {
        self.stopped.lock().map(|s| *s).unwrap_or(true)
    }

    /// Sleeps up to `timeout`; true when shut down meanwhile (returns at once then).
    pub fn wait(&self, timeout: Duration) -> bool {
        let Ok(guard) = self.stopped.lock() else {
            return true;
        };
        match self.wake.wait_timeout_while(guard, timeout, |s| !*s) {
            Ok((s, _)) => *s,
            Err(_) => true,
        }
    }
}

/// Resolves the command line, builds the worker, and runs it on DDS or offline.
/// Exit status: 0 on a clean stop, 1 on a start-up or runtime error, 2 on a usage error.
pub fn main_processor<P: Processor>(info: NodeInfo, build: Build<P>) -> ExitCode {
    run_main(info, |setup| match setup.mode.clone() {
        Mode::Offline { input, output } => {
            let input = input.ok_or_else(|| "--input is required".to_string())?;
            offline::run_processor(setup, build, &input, &output).map_err(|e| format!("{e:#}"))
        }
        Mode::Dds => dds_processor(setup, build),
    })
}

/// Like [`main_processor`] for a [`MultiProcessor`].
pub fn main_multi<P: MultiProcessor>(info: NodeInfo, build: Build<P>) -> ExitCode {
    run_main(info, |setup| match setup.mode.clone() {
        Mode::Offline { input, output } => {
            let input = input.ok_or_else(|| "--input is required".to_string())?;
            offline::run_multi(setup, build, &input, &output).map_err(|e| format!("{e:#}"))
        }
        Mode::Dds => dds_multi(setup, build),
    })
}

/// Like [`main_processor`] for a [`Source`].
pub fn main_source<S: Source>(info: NodeInfo, build: Build<S>) -> ExitCode {
    run_main(info, |setup| match setup.mode.clone() {
        Mode::Offline { output, .. } => {
            offline::run_source(setup, build, &output).map_err(|e| format!("{e:#}"))
        }
        Mode::Dds => dds_source(setup, build),
    })
}

#[cfg(feature = "dds")]
fn dds_processor<P: Processor>(setup: &Setup, build: Build<P>) -> Result<(), String> {
    dds::run_processor(setup, build).map_err(|e| format!("{e:#}"))
}

#[cfg(feature = "dds")]
fn dds_multi<P: MultiProcessor>(setup: &Setup, build: Build<P>) -> Result<(), String> {
    dds::run_multi(setup, build).map_err(|e| format!("{e:#}"))
}

#[cfg(not(feature = "dds"))]
fn dds_multi<P: MultiProcessor>(_: &Setup, _: Build<P>) -> Result<(), String> {
    Err("built without the dds feature: use --input/--output".into())
}

#[cfg(feature = "dds")]
fn dds_source<S: Source>(setup: &Setup, build: Build<S>) -> Result<(), String> {
    dds::run_source(setup, build).map_err(|e| format!("{e:#}"))
}

#[cfg(not(feature = "dds"))]
fn dds_processor<P: Processor>(_: &Setup, _: Build<P>) -> Result<(), String> {
    Err("built without the dds feature: use --input/--output".into())
}

#[cfg(not(feature = "dds"))]
fn dds_source<S: Source>(_: &Setup, _: Build<S>) -> Result<(), String> {
    Err("built without the dds feature: use --output".into())
}

fn run_main(info: NodeInfo, run: impl FnOnce(&Setup) -> Result<(), String>) -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let setup = match Setup::resolve(info, argv, std::env::var("ROS_DOMAIN_ID").ok()) {
        Ok(s) => s,
        Err(StartError::Help(text)) => {
            print!("{text}");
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
    log::set_process_logger(setup.log.clone());
    match run(&setup) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            setup.log.error(&e);
            eprintln!("Error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::params::ParamValue;
    use super::*;
    use crate::msg::PointCloud2;

    fn info() -> NodeInfo {
        NodeInfo {
            name: "filter",
            summary: "test",
            params: vec![ParamSpec::new(
                "voxel_grid.leaf_size",
                ParamValue::Double(0.03),
                "leaf",
            )],
            inputs: vec![Port {
                key: "input",
                topic: "camera/points",
                type_name: PointCloud2::TYPE_NAME,
                qos: qos::CLOUD_IN,
                description: "",
            }],
            outputs: vec![Port {
                key: "output",
                topic: "points_filtered",
                type_name: PointCloud2::TYPE_NAME,
                qos: qos::CLOUD_OUT,
                description: "",
            }],
        }
    }

    fn argv(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn defaults_live_under_barn() {
        let s = Setup::resolve(info(), vec![], None).expect("resolves");
        assert_eq!(s.fqn, "/barn/filter");
        assert_eq!(s.topic("input"), Some("/barn/camera/points"));
        assert_eq!(s.topic("output"), Some("/barn/points_filtered"));
        assert_eq!(s.mode, Mode::Dds);
        assert_eq!(s.domain_id, 0);
    }

    #[test]
    fn namespace_name_remaps_and_domain() {
        let s = Setup::resolve(
            info(),
            argv(&[
                "--input",
                "a.pcd",
                "--output",
                "b.pcd",
                "--ros-args",
                "-r",
                "__ns:=/left",
                "-r",
                "__node:=f2",
                "-r",
                "points_filtered:=/clean",
                "-p",
                "voxel_grid.leaf_size:=0.05",
            ]),
            Some("42".into()),
        )
        .expect("resolves");
        assert_eq!(s.fqn, "/left/f2");
        assert_eq!(s.topic("input"), Some("/left/camera/points"));
        assert_eq!(s.topic("output"), Some("/clean"));
        assert_eq!(s.params.f64("voxel_grid.leaf_size"), Ok(0.05));
        assert_eq!(s.domain_id, 42);
        assert_eq!(
            s.mode,
            Mode::Offline {
                input: Some("a.pcd".into()),
                output: "b.pcd".into()
            }
        );
    }

    #[test]
    fn start_up_errors_name_the_problem() {
        let e = |a: &[&str], d: Option<&str>| {
            Setup::resolve(info(), argv(a), d.map(String::from))
                .expect_err("must fail")
                .to_string()
        };
        assert!(e(&["--ros-args", "-p", "leaf:=1.0"], None).contains("'leaf'"));
        assert!(e(&["--ros-args", "-p", "voxel_grid.leaf_size:=big"], None)
            .contains("'voxel_grid.leaf_size' has type double, got string"));
        assert!(e(&["--frobnicate"], None).contains("--frobnicate"));
        assert!(e(&["--input", "a.pcd"], None).contains("--output"));
        assert!(e(&[], Some("999")).contains("999"));
        assert!(e(
            &["--ros-args", "--params-file", "/nonexistent/p.yaml"],
            None
        )
        .contains("/nonexistent/p.yaml"));
        assert!(matches!(
            Setup::resolve(info(), argv(&["--help"]), None),
            Err(StartError::Help(text)) if text.contains("voxel_grid.leaf_size")
        ));
    }

    #[test]
    fn shutdown_wakes_waiters() {
        let s = Arc::new(Shutdown::default());
        assert!(!s.wait(Duration::from_millis(1)));
        let t = {
            let s = s.clone();
            std::thread::spawn(move || s.wait(Duration::from_secs(30)))
        };
        s.stop();
        assert!(t.join().expect("no panic"));
        assert!(s.is_stopped());
    }
}
