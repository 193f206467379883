//! Running a node over files: the same [`Processor`]/[`Source`] code as on DDS, with a
//! cloud file or an MCAP bag in and out.
//!
//! - Input `.mcap`: every PointCloud2 on the node's (resolved) input topic, in file
//!   order; when the bag has no such topic but exactly one PointCloud2 topic, that one.
//!   Any other input is a cloud file (PCD, PLY, text), one cloud.
//! - Output `.mcap`: every message on its resolved output topic, log time = the input
//!   message's log time (or the header stamp for a source and for file input).
//!   Any other output is a cloud file and takes the one cloud of the node's first
//!   PointCloud2 output (more than one: use a bag).
//! - A [`MultiProcessor`] reads one bag holding all its input topics (several cameras
//!   and `/tf_static`, as `bag merge` or a recorder writes them), messages in file
//!   order, each handed over with its input's index; a single cloud file feeds a node
//!   whose only input is a cloud topic.

use super::{
    checked_inputs, Build, Incoming, Mode, MultiProcessor, Outbox, Outgoing, Processor, Setup,
    Source,
};
use crate::bag::{bag_info, BagReader, BagWriter, TopicHandle};
use crate::cloud::Cloud;
use crate::io;
use crate::msg::point_cloud2::cloud_from_cdr;
use crate::msg::PointCloud2;
use crate::msg::{RosMessage, TfMessage};
use anyhow::{anyhow, bail, Context, Result};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

fn is_bag(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Where outputs go.
enum Sink<'a> {
    Bag {
        writer: Box<BagWriter<BufWriter<File>>>,
        handles: BTreeMap<&'static str, TopicHandle>,
        setup: &'a Setup,
    },
    Cloud {
        path: PathBuf,
        key: &'static str,
        clouds: Vec<Cloud>,
    },
}

impl<'a> Sink<'a> {
    fn open(setup: &'a Setup, path: &Path) -> Result<Sink<'a>> {
        if is_bag(path) {
            let writer = Box::new(BagWriter::create(path)?);
            return Ok(Sink::Bag {
                writer,
                handles: BTreeMap::new(),
                setup,
            });
        }
        io::Format::from_path(path)?;
        let key = setup
            .info
            .outputs
            .iter()
            .find(|p| p.type_name == PointCloud2::TYPE_NAME)
            .map(|p| p.key)
            .ok_or_else(|| anyhow!("{} publishes no clouds: use an .mcap output", setup.name))?;
        Ok(Sink::Cloud {
            path: path.into(),
            key,
            clouds: Vec::new(),
        })
    }

    fn put(&mut self, item: Outgoing, log_time_ns: u64) -> Result<()> {
        match self {
            Sink::Bag {
                writer,
                handles,
                setup,
            } => {
                let handle = match handles.get(item.key) {
                    Some(h) => *h,
                    None => {
                        let port = setup
                            .port(item.key)
                            .ok_or_else(|| anyhow!("no output port '{}'", item.key))?;
                        let topic = setup.topic(item.key).unwrap_or(port.topic);
                        let h = writer.add_topic(topic, port.type_name, &port.qos)?;
                        handles.insert(item.key, h);
                        h
                    }
                };
                writer.write_raw(handle, log_time_ns, log_time_ns, &item.payload)?;
            }
            Sink::Cloud { key, clouds, .. } => {
                if item.key == *key {
                    clouds.push(cloud_from_cdr(&item.payload)?);
                }
            }
        }
        Ok(())
    }

    fn finish(self) -> Result<usize> {
        match self {
            Sink::Bag { writer, .. } => {
                writer.finish()?;
                Ok(0)
            }
            Sink::Cloud { path, clouds, .. } => match clouds.as_slice() {
                [cloud] => {
                    io::write_cloud(&path, cloud)?;
                    Ok(1)
                }
                [] => bail!(
                    "no cloud was produced, so {} was not written",
                    path.display()
                ),
                many => bail!(
                    "{} clouds were produced but {} holds one: use an .mcap output",
                    many.len(),
                    path.display()
                ),
            },
        }
    }
}

fn drain(out: &mut Outbox, sink: &mut Sink<'_>, log_time_ns: Option<u64>) -> Result<usize> {
    let mut n = 0;
    for item in out.drain() {
        let t = log_time_ns.unwrap_or_else(|| u64::try_from(item.stamp_ns).unwrap_or(0));
        sink.put(item, t)?;
        n += 1;
    }
    Ok(n)
}

/// Runs a processor over `input`, writing to `output`.
pub fn run_processor<P: Processor>(
    setup: &Setup,
    build: Build<P>,
    input: &Path,
    output: &Path,
) -> Result<()> {
    debug_assert!(matches!(setup.mode, Mode::Offline { .. }));
    let mut worker = build(&setup.params)?;
    let mut sink = Sink::open(setup, output)?;
    let mut out = Outbox::default();
    let (mut frames, mut dropped, mut sent) = (0u64, 0u64, 0usize);
    let mut step = |cloud: Result<Cloud, String>, log_time: Option<u64>, sink: &mut Sink<'_>| {
        frames += 1;
        let cloud = match cloud {
            Ok(c) => c,
            Err(e) => {
                dropped += 1;
                setup.log.warn(format!("frame {frames} dropped: {e}"));
                return Ok::<(), anyhow::Error>(());
            }
        };
        match worker.process(cloud, &mut out) {
            Ok(()) => sent += drain(&mut out, sink, log_time)?,
            Err(e) => {
                dropped += 1;
                out.drain();
                setup.log.warn(format!("frame {frames} dropped: {e}"));
            }
        }
        Ok(())
    };

    let mut last_log_time = None;
    if is_bag(input) {
        let topic = input_topic(setup, input)?;
        let reader = BagReader::open(input)?;
        for message in reader {
            let message = message.with_context(|| format!("reading {}", input.display()))?;
            if message.topic() != topic {
                continue;
            }
            let cloud = message.decode_cloud().map_err(|e| e.to_string());
            last_log_time = Some(message.log_time_ns);
            step(cloud, last_log_time, &mut sink)?;
        }
    } else {
        let cloud = io::read_cloud(input)?;
        step(Ok(cloud), None, &mut sink)?;
    }
    let finished = worker.finish(&mut out);
    let tally = Tally {
        what: "frame",
        inputs: frames,
        dropped,
        sent,
    };
    end_of_input(setup, finished, out, sink, last_log_time, tally, output)
}

/// What an offline run counted: inputs (called `what` in the log), dropped, written.
struct Tally<'a> {
    what: &'a str,
    inputs: u64,
    dropped: u64,
    sent: usize,
}

/// The end of the input: what the worker still held (`finished`, with its output in
/// `out`: a model under way) is written, the sink closed and the tally logged.
fn end_of_input(
    setup: &Setup,
    finished: Result<(), String>,
    mut out: Outbox,
    mut sink: Sink<'_>,
    last_log_time: Option<u64>,
    tally: Tally<'_>,
    output: &Path,
) -> Result<()> {
    let Tally {
        what,
        inputs,
        dropped,
        mut sent,
    } = tally;
    match finished {
        Ok(()) => sent += drain(&mut out, &mut sink, last_log_time)?,
        Err(e) => {
            out.drain();
            setup.log.warn(format!("at the end of the input: {e}"));
        }
    }
    let files = sink.finish()?;
    setup.log.info(format!(
        "{inputs} input {what}(s), {dropped} dropped, {sent} message(s) written to {}{}",
        output.display(),
        if files == 1 { " (one cloud)" } else { "" }
    ));
    Ok(())
}

/// Runs a multi-input processor over `input` (a bag with its input topics, or a cloud
/// file when its only input is a cloud topic), writing to `output`.
pub fn run_multi<P: MultiProcessor>(
    setup: &Setup,
    build: Build<P>,
    input: &Path,
    output: &Path,
) -> Result<()> {
    let mut worker = build(&setup.params)?;
    let inputs = checked_inputs(&worker).map_err(anyhow::Error::msg)?;
    let mut topics = inputs
        .iter()
        .map(|i| setup.resolve_input(i))
        .collect::<Result<Vec<_>, _>>()?;
    if is_bag(input) {
        let info = bag_info(input)?;
        let present: Vec<&str> = info.topics.iter().map(|t| t.topic.as_str()).collect();
        // One cloud input: the bag's only cloud topic stands in for it, as for a
        // single-input node.
        if let ([only], [topic]) = (inputs.as_slice(), topics.as_mut_slice()) {
            if only.type_name == PointCloud2::TYPE_NAME {
                *topic = pick_input_topic(setup, input, topic)?;
            }
        }
        let missing: Vec<&str> = topics
            .iter()
            .filter(|t| !present.contains(&t.as_str()))
            .map(String::as_str)
            .collect();
        if missing.len() == topics.len() {
            bail!(
                "{} has none of the input topics {} (it has {})",
                input.display(),
                topics.join(", "),
                present.join(", ")
            );
        }
        if !missing.is_empty() {
            setup.log.warn(format!(
                "{} has no {}: those inputs get nothing",
                input.display(),
                missing.join(", ")
            ));
        }
    }
    let mut sink = Sink::open(setup, output)?;
    let mut out = Outbox::default();
    let (mut frames, mut dropped, mut sent) = (0u64, 0u64, 0usize);
    let mut last_log_time = None;
    let mut step = |index: usize,
                    message: Result<Incoming, String>,
                    log_time: Option<u64>,
                    sink: &mut Sink<'_>| {
        frames += 1;
        let result = message.and_then(|m| worker.process(index, m, &mut out));
        match result {
            Ok(()) => sent += drain(&mut out, sink, log_time)?,
            Err(e) => {
                dropped += 1;
                out.drain();
                setup.log.warn(format!(
                    "message {frames} on {} dropped: {e}",
                    topics[index]
                ));
            }
        }
        Ok::<(), anyhow::Error>(())
    };
    if is_bag(input) {
        let reader = BagReader::open(input)?;
        for message in reader {
            let message = message.with_context(|| format!("reading {}", input.display()))?;
            let Some(index) = topics.iter().position(|t| t == message.topic()) else {
                continue;
            };
            let decoded = match inputs[index].type_name {
                t if t == PointCloud2::TYPE_NAME => message.decode_cloud().map(Incoming::Cloud),
                _ => message.decode::<TfMessage>().map(Incoming::Transforms),
            }
            .map_err(|e| e.to_string());
            last_log_time = Some(message.log_time_ns);
            step(index, decoded, last_log_time, &mut sink)?;
        }
    } else {
        let clouds: Vec<usize> = (0..inputs.len())
            .filter(|&i| inputs[i].type_name == PointCloud2::TYPE_NAME)
            .collect();
        if inputs.len() != 1 || clouds.len() != 1 {
            bail!(
                "{} reads {} topics ({}): give an .mcap bag that holds them",
                setup.name,
                topics.len(),
                topics.join(", ")
            );
        }
        let cloud = io::read_cloud(input)?;
        step(0, Ok(Incoming::Cloud(cloud)), None, &mut sink)?;
    }
    let finished = worker.finish(&mut out);
    let tally = Tally {
        what: "message",
        inputs: frames,
        dropped,
        sent,
    };
    end_of_input(setup, finished, out, sink, last_log_time, tally, output)
}

/// The topic of the node's input in a bag: its resolved input topic, or the bag's only
/// PointCloud2 topic.
fn input_topic(setup: &Setup, bag: &Path) -> Result<String> {
    let wanted = setup
        .info
        .inputs
        .first()
        .and_then(|p| setup.topic(p.key))
        .unwrap_or_default()
        .to_string();
    pick_input_topic(setup, bag, &wanted)
}

/// `wanted` if the bag has it, else the bag's only PointCloud2 topic.
fn pick_input_topic(setup: &Setup, bag: &Path, wanted: &str) -> Result<String> {
    let wanted = wanted.to_string();
    let info = bag_info(bag)?;
    if info.topics.iter().any(|t| t.topic == wanted) {
        return Ok(wanted);
    }
    let clouds: Vec<&str> = info
        .topics
        .iter()
        .filter(|t| t.type_name == PointCloud2::TYPE_NAME)
        .map(|t| t.topic.as_str())
        .collect();
    match clouds.as_slice() {
        [only] => {
            setup
                .log
                .info(format!("{} has no {wanted}: reading {only}", bag.display()));
            Ok(only.to_string())
        }
        [] => bail!("{} has no PointCloud2 topic", bag.display()),
        many => bail!(
            "{} has no {wanted} and several PointCloud2 topics ({}): remap the input, e.g. -r {wanted}:={}",
            bag.display(),
            many.join(", "),
            many[0]
        ),
    }
}

/// After this many failed frames in a row an offline source is given up.
const MAX_FAILING_FRAMES: u32 = 100;

/// Runs a source until it is exhausted, writing to `output`. A source that never ends
/// (a camera with `frames` = 0) must be bounded by its own parameters offline.
pub fn run_source<S: Source>(setup: &Setup, build: Build<S>, output: &Path) -> Result<()> {
    let mut source = build(&setup.params)?;
    let mut sink = Sink::open(setup, output)?;
    let mut out = Outbox::default();
    let (mut frames, mut skipped, mut failing) = (0u64, 0u64, 0u32);
    loop {
        match source.next_frame(&mut out) {
            Ok(true) => {
                frames += 1;
                failing = 0;
                drain(&mut out, &mut sink, None)?;
            }
            Ok(false) => break,
            // A bad frame (an unreadable file) is logged and skipped, as on DDS; a source
            // that only fails is stopped.
            Err(e) => {
                out.drain();
                skipped += 1;
                failing += 1;
                setup.log.warn(format!("frame skipped: {e}"));
                if failing >= MAX_FAILING_FRAMES {
                    bail!("{failing} frames in a row failed; stopping (last: {e})");
                }
            }
        }
    }
    if skipped > 0 {
        setup.log.warn(format!("{skipped} frame(s) skipped"));
    }
    drain(&mut out, &mut sink, None)?;
    sink.finish()?;
    setup
        .log
        .info(format!("{frames} frame(s) written to {}", output.display()));
    Ok(())
}
