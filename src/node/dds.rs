//! The DDS transport (ros2-client on RustDDS): the only code that talks to `ros2_client`.
//!
//! A [`DdsNode`] is a ROS 2 node on the domain `ROS_DOMAIN_ID` names, with its declared
//! parameters served to `ros2 param list/get/set`, `/rosout` logging, and a spinner
//! thread for discovery and the parameter services. Messages go out as raw CDR payloads
//! ([`RawPublisher`]), so one publisher type serves every message type, and come in typed.

use super::log::LogSink;
use super::params::{ParamValue, Params};
use super::{
    args::LogLevel, checked_inputs, Build, Incoming, MultiProcessor, Outbox, Processor, Setup,
    Shutdown, Source,
};
use crate::bag::{Durability, History, Qos, Reliability};
use crate::cloud::Cloud;
use crate::msg::{PointCloud2, RosMessage, TfMessage, CDR_LE_HEADER};
use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::dds::rustdds::{policy, QosPolicies, QosPolicyBuilder, TopicKind};
use ros2_client::qos::{Durability as RosDurability, History as RosHistory, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions,
    ParameterValue as RosValue, Publisher, QosProfile, RosoutRaw, Subscription,
};
use serde::de::DeserializeOwned;
use serde::ser::{Serialize, SerializeTuple, Serializer};
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Our QoS as a ros2-client profile. A reliable writer waits up to 20 ms for room in a
/// full history (a slow reader must not stall a 25 Hz camera for long).
pub fn ros_qos(q: &Qos) -> QosProfile {
    let base = QosProfile::subscription_default();
    let base = match q.reliability {
        Reliability::BestEffort => base.reliability_best_effort(),
        _ => base.reliability_reliable(WhenFull::Wait(Duration::from_millis(20))),
    };
    let base = match q.durability {
        Durability::TransientLocal => base.durability(RosDurability::TransientLocal),
        _ => base.durability(RosDurability::Volatile),
    };
    match q.history {
        History::KeepAll => base.history(RosHistory::KeepAll),
        _ => base.history(RosHistory::KeepLast {
            depth: q.depth.max(1) as usize,
        }),
    }
}

/// The depth of a transient-local keep-last QoS (None for any other).
fn durable_depth(q: &Qos) -> Option<usize> {
    match (q.durability, q.history) {
        (Durability::TransientLocal, History::KeepLast) => Some(q.depth.max(1) as usize),
        _ => None,
    }
}

/// The DDS QoS of a transient-local keep-last writer of `depth`: the profile plus a
/// resource limit of `depth` samples.
///
/// Without it RustDDS 0.15 keeps every sample no matched reader has acknowledged, and
/// with no reader matched it keeps them all (up to 8192): its writer drops samples only
/// in a cache cleaning every 4 s, which spares anything beyond the depth until every
/// reader acknowledged it, and the resource limit (`max_samples`) is the only bound it
/// applies regardless. A late joiner got the whole backlog. With the limit the history
/// is cut back to `depth` at each cleaning: a late joiner receives at most `depth`
/// samples plus those written in the last 4 s, oldest first (the README's QoS section).
/// The limit also bounds the unacknowledged samples in flight to a reader (the writer
/// then waits, as for a full history).
/// ros2-client's `QosProfile` has no resource limits, so the limit goes on the topic,
/// whose QoS the writer inherits.
pub fn durable_topic_qos(profile: &QosProfile, depth: usize) -> QosPolicies {
    // The cleaning keeps `max_samples` + 1 (it cuts before `last - max_samples`); a limit
    // of 0 means none, so a depth of 1 keeps 2.
    let limit = i32::try_from(depth.saturating_sub(1).max(1)).unwrap_or(i32::MAX);
    let limits = QosPolicyBuilder::new()
        .resource_limits(policy::ResourceLimits {
            max_samples: limit,
            max_instances: 1,
            max_samples_per_instance: limit,
        })
        .build();
    QosPolicies::from(profile).modify_by(&limits)
}

/// `pkg/msg/Type` as ros2-client's type name.
pub fn message_type(full: &str) -> Result<MessageTypeName> {
    let parts: Vec<&str> = full.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] | [pkg, ty] => Ok(MessageTypeName::new(pkg, ty)),
        _ => bail!("'{full}' is not a message type name (pkg/msg/Type)"),
    }
}

/// `sensor_msgs::msg::dds_::PointCloud2_` (a DDS type name) as `sensor_msgs/msg/PointCloud2`.
pub fn ros_type_from_dds(dds: &str) -> Option<String> {
    let mut parts = dds.split("::");
    let (pkg, kind, dds_, ty) = (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    if dds_ != "dds_" || parts.next().is_some() {
        return None;
    }
    Some(format!("{pkg}/{kind}/{}", ty.strip_suffix('_')?))
}

/// `rt/barn/points` (a DDS topic name) as `/barn/points`; None for non-topic names
/// (services `rq/`, `rr/`, and DDS built-ins).
pub fn ros_topic_from_dds(dds: &str) -> Option<String> {
    dds.strip_prefix("rt/").map(|rest| format!("/{rest}"))
}

fn topic_name(absolute: &str) -> Result<Name> {
    let (ns, base) = absolute
        .rsplit_once('/')
        .ok_or_else(|| anyhow!("topic '{absolute}' is not absolute"))?;
    let ns = if ns.is_empty() { "/" } else { ns };
    Name::new(ns, base).map_err(|e| anyhow!("topic '{absolute}': {e:?}"))
}

/// A CDR body published as it is: serialized as 8-byte words (aligned, since the body
/// starts at offset 0) and a byte tail, which the CDR serializer writes verbatim.
struct RawBody(Vec<u8>);

impl std::fmt::Debug for RawBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RawBody({} bytes)", self.0.len())
    }
}

impl Serialize for RawBody {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let words = self.0.chunks_exact(8);
        let tail = words.remainder();
        let mut t = s.serialize_tuple(self.0.len() / 8 + tail.len())?;
        for w in words {
            let mut b = [0u8; 8];
            b.copy_from_slice(w);
            t.serialize_element(&u64::from_le_bytes(b))?;
        }
        for byte in tail {
            t.serialize_element(byte)?;
        }
        t.end()
    }
}

/// A publisher of ready-made CDR payloads.
pub struct RawPublisher {
    inner: Publisher<RawBody>,
    topic: String,
}

impl RawPublisher {
    /// Publishes a payload (little-endian CDR, encapsulation header first).
    pub fn publish(&self, payload: &[u8]) -> Result<()> {
        let body = payload
            .strip_prefix(&CDR_LE_HEADER[..2])
            .filter(|_| payload.len() >= 4)
            .map(|_| &payload[4..])
            .ok_or_else(|| anyhow!("{}: payload is not little-endian CDR", self.topic))?;
        self.inner
            .publish(RawBody(body.to_vec()))
            .map_err(|e| anyhow!("publishing on {}: {e:?}", self.topic))
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// How many readers are matched to this publisher now.
    pub fn reader_count(&self, dds: &DdsNode) -> usize {
        self.inner.get_subscription_count(&dds.node)
    }
}

struct Rosout(ros2_client::dds::NodeLoggingHandle);

impl LogSink for Rosout {
    fn log(&self, level: LogLevel, logger: &str, text: &str) {
        let stamp = ros2_client::builtin_interfaces::Time::now();
        let level = match level {
            LogLevel::Debug => ros2_client::ros2::LogLevel::Debug,
            LogLevel::Info => ros2_client::ros2::LogLevel::Info,
            LogLevel::Warn => ros2_client::ros2::LogLevel::Warn,
            LogLevel::Error => ros2_client::ros2::LogLevel::Error,
            LogLevel::Fatal => ros2_client::ros2::LogLevel::Fatal,
        };
        self.0.rosout_raw(stamp, level, logger, text, "", "", 0);
    }
}

/// A parameter value as ros2-client's.
pub fn to_ros(v: &ParamValue) -> RosValue {
    match v {
        ParamValue::Bool(b) => RosValue::Boolean(*b),
        ParamValue::Integer(i) => RosValue::Integer(*i),
        ParamValue::Double(d) => RosValue::Double(*d),
        ParamValue::String(s) => RosValue::String(s.clone()),
        ParamValue::BoolArray(v) => RosValue::BooleanArray(v.clone()),
        ParamValue::IntegerArray(v) => RosValue::IntegerArray(v.clone()),
        ParamValue::DoubleArray(v) => RosValue::DoubleArray(v.clone()),
        ParamValue::StringArray(v) => RosValue::StringArray(v.clone()),
    }
}

/// A ros2-client parameter value as ours (None for a type we do not declare).
pub fn from_ros(v: &RosValue) -> Option<ParamValue> {
    Some(match v {
        RosValue::Boolean(b) => ParamValue::Bool(*b),
        RosValue::Integer(i) => ParamValue::Integer(*i),
        RosValue::Double(d) => ParamValue::Double(*d),
        RosValue::String(s) => ParamValue::String(s.clone()),
        RosValue::BooleanArray(v) => ParamValue::BoolArray(v.clone()),
        RosValue::IntegerArray(v) => ParamValue::IntegerArray(v.clone()),
        RosValue::DoubleArray(v) => ParamValue::DoubleArray(v.clone()),
        RosValue::StringArray(v) => ParamValue::StringArray(v.clone()),
        RosValue::NotSet | RosValue::ByteArray(_) => return None,
    })
}

/// Checks a full set of parameters (builds the node's worker with them).
pub type Validate = Arc<dyn Fn(&Params) -> Result<(), String> + Send + Sync>;

/// Parameters shared with the parameter services: the current values, and whether
/// `ros2 param set` changed them since the worker was last built.
#[derive(Clone)]
pub struct SharedParams {
    current: Arc<Mutex<Params>>,
    changed: Arc<AtomicBool>,
}

impl SharedParams {
    /// The current parameters (None if a thread panicked holding them).
    pub fn current(&self) -> Option<Params> {
        self.current.lock().ok().map(|p| p.clone())
    }

    /// Replaces the parameters (already checked); marks them changed if they differ.
    pub fn replace(&self, next: Params) {
        if let Ok(mut cur) = self.current.lock() {
            if *cur != next {
                *cur = next;
                self.changed.store(true, Ordering::Release);
            }
        }
    }

    /// The new parameters if they changed since the last call.
    pub fn take_changed(&self) -> Option<Params> {
        if self.changed.swap(false, Ordering::AcqRel) {
            self.current.lock().ok().map(|p| p.clone())
        } else {
            None
        }
    }
}

/// A ROS 2 node on DDS with a spinner thread.
pub struct DdsNode {
    pub node: Node,
    pub context: Context,
    pub params: SharedParams,
    spinner: Option<JoinHandle<()>>,
    services: Option<super::param_services::ParamServices>,
}

impl DdsNode {
    /// Joins the domain, creates the node, serves its parameters (each `ros2 param set`
    /// is checked by type, by range and by `validate`, which builds the worker with the
    /// new value), starts the spinner, and sends log lines to `/rosout`.
    pub fn start(setup: &Setup, validate: Option<Validate>) -> Result<DdsNode> {
        let context = Context::with_options(ContextOptions::new().domain_id(setup.domain_id))
            .map_err(|e| anyhow!("cannot join DDS domain {}: {e:?}", setup.domain_id))?;
        let shared = SharedParams {
            current: Arc::new(Mutex::new(setup.params.clone())),
            changed: Arc::new(AtomicBool::new(false)),
        };
        // The parameter services are ours (super::param_services): ros2-client's own
        // answer DescribeParameters without descriptions or ranges.
        let options = NodeOptions::new()
            .enable_rosout(setup.rosout)
            .start_parameter_services(false);
        let node_name = NodeName::new(&setup.namespace, &setup.name)
            .map_err(|e| anyhow!("node name {}: {e:?}", setup.fqn))?;
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| anyhow!("cannot create node {}: {e:?}", setup.fqn))?;
        if setup.rosout {
            setup.log.set_sink(Arc::new(Rosout(node.logging_handle())));
        }
        let services = super::param_services::start(
            &mut node,
            &context,
            &setup.fqn,
            shared.clone(),
            validate,
            setup.log.clone(),
        )?;
        let spinner = node
            .spinner()
            .map_err(|e| anyhow!("cannot start the spinner: {e:?}"))?;
        let log = setup.log.clone();
        let handle = std::thread::Builder::new()
            .name("ros-spinner".into())
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    log.error(format!("spinner stopped: {e:?}"));
                }
            })
            .context("cannot start the spinner thread")?;
        Ok(DdsNode {
            node,
            context,
            params: shared,
            spinner: Some(handle),
            services: Some(services),
        })
    }

    /// A publisher of raw payloads of `type_name` on the absolute topic `topic`.
    pub fn raw_publisher(
        &mut self,
        topic: &str,
        type_name: &str,
        qos: &Qos,
    ) -> Result<RawPublisher> {
        let profile = ros_qos(qos);
        let name = topic_name(topic)?;
        let ty = message_type(type_name)?;
        let t = match durable_depth(qos) {
            // A durable writer's history is bounded by a resource limit of its depth
            // (see `durable_topic_qos`); the topic carries it to the writer.
            Some(depth) => self
                .context
                .domain_participant()
                .create_topic(
                    format!("rt{topic}"),
                    ty.dds_msg_type(),
                    &durable_topic_qos(&profile, depth),
                    TopicKind::NoKey,
                )
                .map_err(|e| anyhow!("topic {topic}: {e:?}"))?,
            None => self
                .node
                .create_topic(&name, ty, &profile)
                .map_err(|e| anyhow!("topic {topic}: {e:?}"))?,
        };
        let inner = self
            .node
            .create_publisher::<RawBody>(&t, Some(profile))
            .map_err(|e| anyhow!("publisher on {topic}: {e:?}"))?;
        Ok(RawPublisher {
            inner,
            topic: topic.into(),
        })
    }

    /// A typed subscription on the absolute topic `topic`.
    pub fn subscription<T: DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        type_name: &str,
        qos: &Qos,
    ) -> Result<Subscription<T>> {
        let profile = ros_qos(qos);
        let t = self
            .node
            .create_topic(&topic_name(topic)?, message_type(type_name)?, &profile)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        self.node
            .create_subscription::<T>(&t, Some(profile))
            .map_err(|e| anyhow!("subscription on {topic}: {e:?}"))
    }

    /// Topics seen on the domain: (ROS name, ROS type), sorted, without duplicates.
    pub fn discovered_topics(&self) -> Vec<(String, String)> {
        let mut topics: Vec<(String, String)> = self
            .context
            .discovered_topics()
            .into_iter()
            .filter_map(|t| {
                Some((
                    ros_topic_from_dds(&t.name)?,
                    ros_type_from_dds(&t.type_name).unwrap_or(t.type_name),
                ))
            })
            .collect();
        topics.sort();
        topics.dedup();
        topics
    }
}

impl Drop for DdsNode {
    fn drop(&mut self) {
        self.services.take();
        self.node.stop_spinner();
        if let Some(h) = self.spinner.take() {
            let _ = h.join();
        }
    }
}

/// Waits for samples on one subscription, waking at least every `tick` to check for
/// shutdown.
pub struct Waiter {
    poll: Poll,
    events: Events,
}

impl Waiter {
    pub fn new<T: DeserializeOwned + 'static>(sub: &mut Subscription<T>) -> Result<Waiter> {
        let poll = Poll::new().context("cannot create a poller")?;
        poll.registry()
            .register(sub, Token(0), Interest::READABLE)
            .context("cannot watch the subscription")?;
        Ok(Waiter {
            poll,
            events: Events::with_capacity(4),
        })
    }

    /// A waiter on no subscription yet ([`Waiter::watch`] adds them).
    pub fn empty() -> Result<Waiter> {
        Ok(Waiter {
            poll: Poll::new().context("cannot create a poller")?,
            events: Events::with_capacity(16),
        })
    }

    /// Watches one more subscription.
    pub fn watch<T: DeserializeOwned + 'static>(
        &mut self,
        sub: &mut Subscription<T>,
        token: usize,
    ) -> Result<()> {
        self.poll
            .registry()
            .register(sub, Token(token), Interest::READABLE)
            .context("cannot watch the subscription")
    }

    /// Blocks until the subscription may have data or `timeout` passes.
    pub fn wait(&mut self, timeout: Duration) {
        // An interrupted poll (a signal) simply returns early.
        let _ = self.poll.poll(&mut self.events, Some(timeout));
    }
}

/// Publishers for a node's output ports, by key.
fn publishers(dds: &mut DdsNode, setup: &Setup) -> Result<BTreeMap<&'static str, RawPublisher>> {
    let mut out = BTreeMap::new();
    for port in &setup.info.outputs {
        let topic = setup.topic(port.key).unwrap_or(port.topic);
        out.insert(
            port.key,
            dds.raw_publisher(topic, port.type_name, &port.qos)?,
        );
    }
    Ok(out)
}

fn send(out: &mut Outbox, pubs: &BTreeMap<&'static str, RawPublisher>, setup: &Setup) {
    for item in out.drain() {
        match pubs.get(item.key) {
            Some(p) => {
                if let Err(e) = p.publish(&item.payload) {
                    setup.log.warn(format!("{e:#}"));
                }
            }
            None => setup.log.error(format!("no output port '{}'", item.key)),
        }
    }
}

fn validator<T: 'static>(build: Build<T>) -> Validate {
    Arc::new(move |p: &Params| build(p).map(|_| ()).map_err(|e| e.to_string()))
}

/// Frame statistics, logged every few seconds while frames arrive.
struct Stats {
    since: Instant,
    frames: u64,
    dropped: u64,
    busy: Duration,
    last: String,
}

impl Stats {
    const EVERY: Duration = Duration::from_secs(2);

    fn new() -> Stats {
        Stats {
            since: Instant::now(),
            frames: 0,
            dropped: 0,
            busy: Duration::ZERO,
            last: String::new(),
        }
    }

    fn frame(&mut self, points_in: usize, out: &Outbox, took: Duration) {
        self.frames += 1;
        self.busy += took;
        let clouds: Vec<String> = out
            .items()
            .iter()
            .filter_map(|m| m.points.map(|n| format!("{n} points out on '{}'", m.key)))
            .collect();
        self.last = format!("last frame: {points_in} points in, {}", clouds.join(", "));
    }

    fn report(&mut self, log: &super::log::Logger) {
        let elapsed = self.since.elapsed();
        if elapsed < Self::EVERY {
            return;
        }
        if self.frames + self.dropped > 0 {
            log.info(format!(
                "{:.1} Hz, {:.2} ms/frame, {} dropped; {}",
                self.frames as f64 / elapsed.as_secs_f64(),
                self.busy.as_secs_f64() * 1e3 / self.frames.max(1) as f64,
                self.dropped,
                self.last
            ));
        }
        *self = Stats::new();
    }
}

/// The topics of a node's publishers, for its start-up line.
fn published(pubs: &BTreeMap<&'static str, RawPublisher>) -> String {
    pubs.values()
        .map(|p| p.topic())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Rebuilds the worker when `ros2 param set` changed the parameters (the new values were
/// already checked by building once in the validator).
fn rebuild_on_change<T>(dds: &DdsNode, build: Build<T>, worker: &mut T, setup: &Setup) {
    if let Some(params) = dds.params.take_changed() {
        match build(&params) {
            Ok(w) => {
                *worker = w;
                setup.log.info("parameters changed: worker rebuilt");
            }
            Err(e) => setup.log.error(format!("parameters rejected: {e}")),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Waiting for readers before the first message (the `wait_for_readers` parameter)

/// How often the matched-reader count is looked at while waiting.
const READER_POLL: Duration = Duration::from_millis(20);

/// How long a processor holds its first frames when its output has no reader yet.
const HOLD: Duration = Duration::from_secs(1);

/// Most frames a processor holds meanwhile (the oldest are dropped beyond).
const MAX_HELD: usize = 256;

/// True when the node's first output port has a matched reader (or the node has none).
fn first_output_matched(
    dds: &DdsNode,
    pubs: &BTreeMap<&'static str, RawPublisher>,
    setup: &Setup,
) -> bool {
    setup
        .info
        .outputs
        .first()
        .and_then(|port| pubs.get(port.key))
        .is_none_or(|p| p.reader_count(dds) > 0)
}

/// The first messages that find no reader on the node's first output are held a moment
/// ([`HOLD`], at most half of `wait_for_readers`), in case the node downstream subscribes
/// just after us (it too waited for its readers).
struct FirstHold {
    /// Not yet decided (set while `wait_for_readers` is on and nothing has arrived).
    armed: bool,
    /// Holding until then, or until the output's reader matches.
    until: Option<Instant>,
}

impl FirstHold {
    fn new(setup: &Setup) -> FirstHold {
        FirstHold {
            armed: setup.wait_for_readers().is_some(),
            until: None,
        }
    }

    fn holding(&self) -> bool {
        self.until.is_some()
    }

    /// True while the `pending` messages received so far are to be held back.
    fn holds(
        &mut self,
        pending: usize,
        dds: &DdsNode,
        pubs: &BTreeMap<&'static str, RawPublisher>,
        setup: &Setup,
    ) -> bool {
        if self.armed && pending > 0 {
            self.armed = false;
            if let Some(limit) = setup.wait_for_readers() {
                if !first_output_matched(dds, pubs, setup) {
                    self.until = Some(Instant::now() + HOLD.min(limit / 2));
                }
            }
        }
        if let Some(until) = self.until {
            if first_output_matched(dds, pubs, setup) {
                setup.log.info(format!(
                    "reader on the output matched: {pending} held message(s) go on"
                ));
            } else if Instant::now() < until {
                return true;
            }
            self.until = None;
        }
        false
    }
}

/// Drops the oldest of the messages held beyond [`MAX_HELD`], counting each as a message
/// received (`received`) and dropped.
fn trim_held<T>(pending: &mut VecDeque<T>, received: &mut u64, stats: &mut Stats, setup: &Setup) {
    while pending.len() > MAX_HELD {
        pending.pop_front();
        *received += 1;
        stats.dropped += 1;
        setup.log.warn(format!(
            "message {received} dropped: more than {MAX_HELD} held"
        ));
    }
}

/// How a wait for readers ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ReaderWait {
    Matched,
    TimedOut,
    ShutDown,
}

/// Waits until the node's first output port has a matched reader, up to `limit`, and
/// logs how it ended.
fn wait_for_reader(
    dds: &DdsNode,
    pubs: &BTreeMap<&'static str, RawPublisher>,
    setup: &Setup,
    limit: Duration,
    shutdown: &Shutdown,
) -> ReaderWait {
    let Some(publisher) = setup
        .info
        .outputs
        .first()
        .and_then(|port| pubs.get(port.key))
    else {
        return ReaderWait::Matched;
    };
    let started = Instant::now();
    loop {
        if publisher.reader_count(dds) > 0 {
            setup.log.info(format!(
                "reader on {} matched after {} ms",
                publisher.topic(),
                started.elapsed().as_millis()
            ));
            return ReaderWait::Matched;
        }
        let waited = started.elapsed();
        if waited >= limit {
            setup.log.info(format!(
                "no reader on {} after {:.1} s ({}): going on",
                publisher.topic(),
                waited.as_secs_f64(),
                super::WAIT_FOR_READERS
            ));
            return ReaderWait::TimedOut;
        }
        if shutdown.wait(READER_POLL.min(limit - waited)) {
            return ReaderWait::ShutDown;
        }
    }
}

/// Serves a processor on DDS until Ctrl-C or SIGTERM.
pub fn run_processor<P: Processor>(setup: &Setup, build: Build<P>) -> Result<()> {
    let shutdown = Shutdown::global();
    let mut worker = build(&setup.params)?;
    let mut dds = DdsNode::start(setup, Some(validator(build)))?;
    let pubs = publishers(&mut dds, setup)?;
    let port = setup
        .info
        .inputs
        .first()
        .ok_or_else(|| anyhow!("{} has no input", setup.name))?;
    let topic = setup.topic(port.key).unwrap_or(port.topic).to_string();
    // Subscribe once our own output has a reader (or half the wait has passed), so the
    // node upstream, waiting for us, starts when the whole chain listens.
    if let Some(limit) = setup.wait_for_readers() {
        if wait_for_reader(&dds, &pubs, setup, limit / 2, &shutdown) == ReaderWait::ShutDown {
            return Ok(());
        }
    }
    let mut sub = dds.subscription::<PointCloud2>(&topic, port.type_name, &port.qos)?;
    let mut waiter = Waiter::new(&mut sub)?;
    setup.log.info(format!(
        "{} up on domain {}: {topic} -> {}",
        setup.fqn,
        setup.domain_id,
        published(&pubs)
    ));
    let mut out = Outbox::default();
    let mut frames = 0u64;
    let mut stats = Stats::new();
    let mut pending: VecDeque<PointCloud2> = VecDeque::new();
    let mut hold = FirstHold::new(setup);
    while !shutdown.is_stopped() {
        waiter.wait(if hold.holding() {
            READER_POLL
        } else {
            Duration::from_millis(100)
        });
        stats.report(&setup.log);
        rebuild_on_change(&dds, build, &mut worker, setup);
        loop {
            match sub.take() {
                Ok(Some((msg, _info))) => pending.push_back(msg),
                Ok(None) => break,
                Err(e) => setup
                    .log
                    .warn(format!("dropped a sample on {topic}: {e:?}")),
            }
        }
        trim_held(&mut pending, &mut frames, &mut stats, setup);
        if hold.holds(pending.len(), &dds, &pubs, setup) {
            continue;
        }
        while let Some(msg) = pending.pop_front() {
            frames += 1;
            let cloud = match Cloud::try_from(&msg) {
                Ok(c) => c,
                Err(e) => {
                    setup
                        .log
                        .warn(format!("frame {frames} on {topic} dropped: {e}"));
                    continue;
                }
            };
            let points_in = cloud.len();
            let started = Instant::now();
            match worker.process(cloud, &mut out) {
                Ok(()) => {
                    stats.frame(points_in, &out, started.elapsed());
                    send(&mut out, &pubs, setup);
                }
                Err(e) => {
                    out.drain();
                    stats.dropped += 1;
                    setup.log.warn(format!("frame {frames} dropped: {e}"));
                }
            }
        }
    }
    setup
        .log
        .info(format!("shutting down after {frames} frame(s)"));
    Ok(())
}

/// One subscription of a multi-input node, of one of the types it can take.
enum AnySubscription {
    Cloud(Subscription<PointCloud2>),
    Transforms(Subscription<TfMessage>),
}

impl AnySubscription {
    /// Everything received so far, in arrival order; a sample that does not decode is
    /// logged and dropped.
    fn drain(&mut self, topic: &str, setup: &Setup, into: &mut Vec<Incoming>) {
        loop {
            let next = match self {
                AnySubscription::Cloud(sub) => match sub.take() {
                    Ok(Some((msg, _))) => Cloud::try_from(&msg)
                        .map(Incoming::Cloud)
                        .map_err(|e| e.to_string()),
                    Ok(None) => return,
                    Err(e) => Err(format!("{e:?}")),
                },
                AnySubscription::Transforms(sub) => match sub.take() {
                    Ok(Some((msg, _))) => Ok(Incoming::Transforms(msg)),
                    Ok(None) => return,
                    Err(e) => Err(format!("{e:?}")),
                },
            };
            match next {
                Ok(m) => into.push(m),
                Err(e) => setup.log.warn(format!("dropped a sample on {topic}: {e}")),
            }
        }
    }
}

/// Serves a multi-input processor on DDS until Ctrl-C or SIGTERM: one subscription per
/// input, messages handed over in arrival order with their input's index. As for a
/// single-input processor, the subscriptions are made once the first output has a
/// reader (or half of `wait_for_readers` passed), and the first messages are held a
/// moment when it has none yet.
pub fn run_multi<P: MultiProcessor>(setup: &Setup, build: Build<P>) -> Result<()> {
    let shutdown = Shutdown::global();
    let mut worker = build(&setup.params)?;
    let inputs = checked_inputs(&worker).map_err(|e| anyhow!(e))?;
    let topics = inputs
        .iter()
        .map(|i| setup.resolve_input(i))
        .collect::<Result<Vec<_>, _>>()?;
    let mut dds = DdsNode::start(setup, Some(validator(build)))?;
    let pubs = publishers(&mut dds, setup)?;
    if let Some(limit) = setup.wait_for_readers() {
        if wait_for_reader(&dds, &pubs, setup, limit / 2, &shutdown) == ReaderWait::ShutDown {
            return Ok(());
        }
    }
    let mut waiter = Waiter::empty()?;
    let mut subs = Vec::with_capacity(inputs.len());
    for (k, (input, topic)) in inputs.iter().zip(&topics).enumerate() {
        let sub = if input.type_name == TfMessage::TYPE_NAME {
            let mut s = dds.subscription::<TfMessage>(topic, input.type_name, &input.qos)?;
            waiter.watch(&mut s, k)?;
            AnySubscription::Transforms(s)
        } else {
            let mut s = dds.subscription::<PointCloud2>(topic, input.type_name, &input.qos)?;
            waiter.watch(&mut s, k)?;
            AnySubscription::Cloud(s)
        };
        subs.push(sub);
    }
    setup.log.info(format!(
        "{} up on domain {}: {} -> {}",
        setup.fqn,
        setup.domain_id,
        topics.join(", "),
        published(&pubs)
    ));
    let mut out = Outbox::default();
    let mut messages = 0u64;
    let mut stats = Stats::new();
    let mut pending: VecDeque<(usize, Incoming)> = VecDeque::new();
    let mut hold = FirstHold::new(setup);
    let mut arrived = Vec::new();
    while !shutdown.is_stopped() {
        waiter.wait(if hold.holding() {
            READER_POLL
        } else {
            Duration::from_millis(100)
        });
        stats.report(&setup.log);
        if let Some(params) = dds.params.take_changed() {
            match build(&params) {
                Ok(w) if w.inputs() == inputs => {
                    worker = w;
                    setup.log.info("parameters changed: worker rebuilt");
                }
                Ok(_) => setup.log.error(
                    "parameters changed the input topics: restart the node for them to apply",
                ),
                Err(e) => setup.log.error(format!("parameters rejected: {e}")),
            }
        }
        // Every subscription is drained each round (the poller is edge-triggered).
        for (k, sub) in subs.iter_mut().enumerate() {
            sub.drain(&topics[k], setup, &mut arrived);
            pending.extend(arrived.drain(..).map(|m| (k, m)));
        }
        trim_held(&mut pending, &mut messages, &mut stats, setup);
        if hold.holds(pending.len(), &dds, &pubs, setup) {
            continue;
        }
        while let Some((k, message)) = pending.pop_front() {
            messages += 1;
            let points_in = match &message {
                Incoming::Cloud(c) => c.len(),
                Incoming::Transforms(_) => 0,
            };
            let started = Instant::now();
            match worker.process(k, message, &mut out) {
                Ok(()) => {
                    if points_in > 0 || !out.is_empty() {
                        stats.frame(points_in, &out, started.elapsed());
                    }
                    send(&mut out, &pubs, setup);
                }
                Err(e) => {
                    out.drain();
                    stats.dropped += 1;
                    setup
                        .log
                        .warn(format!("message {messages} on {} dropped: {e}", topics[k]));
                }
            }
        }
    }
    setup
        .log
        .info(format!("shutting down after {messages} message(s)"));
    Ok(())
}

/// Runs a source on DDS: a frame every period until exhausted, Ctrl-C or SIGTERM.
pub fn run_source<S: Source>(setup: &Setup, build: Build<S>) -> Result<()> {
    let shutdown = Shutdown::global();
    let mut source = build(&setup.params)?;
    let mut dds = DdsNode::start(setup, Some(validator(build)))?;
    let pubs = publishers(&mut dds, setup)?;
    setup.log.info(format!(
        "{} up on domain {}: publishing {}",
        setup.fqn,
        setup.domain_id,
        published(&pubs)
    ));
    if let Some(limit) = setup.wait_for_readers() {
        if wait_for_reader(&dds, &pubs, setup, limit, &shutdown) == ReaderWait::ShutDown {
            return Ok(());
        }
    }
    let mut out = Outbox::default();
    let mut next = Instant::now();
    let mut frames = 0u64;
    while !shutdown.is_stopped() {
        rebuild_on_change(&dds, build, &mut source, setup);
        match source.next_frame(&mut out) {
            Ok(true) => {
                frames += 1;
                send(&mut out, &pubs, setup);
            }
            Ok(false) => {
                send(&mut out, &pubs, setup);
                setup
                    .log
                    .info(format!("source exhausted after {frames} frame(s)"));
                // Give reliable readers a moment to fetch the last samples.
                shutdown.wait(Duration::from_millis(500));
                break;
            }
            Err(e) => {
                out.drain();
                setup.log.warn(format!("frame skipped: {e}"));
            }
        }
        next += source.period();
        let now = Instant::now();
        if next < now {
            next = now;
        }
        if shutdown.wait(next - now) {
            break;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_names_map_to_ros_names() {
        assert_eq!(
            ros_type_from_dds("sensor_msgs::msg::dds_::PointCloud2_").as_deref(),
            Some("sensor_msgs/msg/PointCloud2")
        );
        assert_eq!(ros_type_from_dds("PointCloud2"), None);
        assert_eq!(
            ros_topic_from_dds("rt/barn/body_size").as_deref(),
            Some("/barn/body_size")
        );
        assert_eq!(ros_topic_from_dds("rq/x/get_parametersRequest"), None);
    }

    #[test]
    fn raw_body_serializes_verbatim() {
        for len in [0usize, 1, 7, 8, 9, 16, 1001] {
            let body: Vec<u8> = (0..len).map(|i| (i * 37 % 251) as u8).collect();
            let bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&RawBody(body.clone()))
                .expect("serializes");
            assert_eq!(bytes, body, "len {len}");
        }
    }

    #[test]
    fn qos_maps_presets() {
        let q = ros_qos(&super::super::qos::MEASUREMENT);
        assert_eq!(q.durability, RosDurability::TransientLocal);
        assert_eq!(q.history, RosHistory::KeepLast { depth: 10 });
        let q = ros_qos(&super::super::qos::CLOUD_IN);
        assert_eq!(q.reliability, ros2_client::qos::Reliability::BestEffort);
    }
}
