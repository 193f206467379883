//! The six rcl_interfaces parameter services of a node (`get_parameters`,
//! `get_parameter_types`, `set_parameters`, `set_parameters_atomically`,
//! `list_parameters`, `describe_parameters`), served from the node's declared
//! [`ParamSpec`](crate::params::ParamSpec)s and current [`Params`] on a thread of their own.
//!
//! ros2-client's built-in services answer DescribeParameters with a fixed "(description
//! missing, not implemented)" and no ranges; these answer with each parameter's
//! description, type, read-only flag (all of ours may be set at run time) and its
//! `FloatingPointRange` / `IntegerRange` where the spec has one. Semantics follow rclcpp:
//! unknown names get a `NOT_SET` value or type; ListParameters filters by prefixes and
//! depth (0: any depth); a set is type-checked, range-checked and validated by building
//! the node's worker, and refused with the reason otherwise. `use_sim_time`, which every
//! ROS node has, is listed and accepts only `false`.
//!
//! Checked against rclpy's parameter client (tests/interop/rclpy_peer.py) and by
//! tests/dds_params.rs.

use super::dds::{from_ros, to_ros, SharedParams, Validate};
use super::log::Logger;
use crate::params::{ParamRange, Params};
use anyhow::{anyhow, Result};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::dds::rustdds::{
    self, no_key::DataWriter, CDRSerializerAdapter, QosPolicies, SampleIdentity, SequenceNumber,
    Timestamp, TopicKind, WriteOptionsBuilder,
};
use ros2_client::parameters::raw;
use ros2_client::qos::{History, WhenFull};
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Context, Message, MessageInfo, Name, Node, NodeName, ParameterValue as RosValue, QosProfile,
    RmwRequestId, ServiceTypeName, Subscription,
};
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// ROS's own parameter of every node; we run on wall time only.
const USE_SIM_TIME: &str = "use_sim_time";

/// How often the service thread looks at its stop flag.
const TICK: Duration = Duration::from_millis(100);

/// The running services; dropping this stops their thread.
pub struct ParamServices {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for ParamServices {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What the services answer from.
struct State {
    params: SharedParams,
    validate: Option<Validate>,
}

impl State {
    fn current(&self) -> Option<Params> {
        self.params.current()
    }

    fn value(&self, name: &str) -> RosValue {
        if name == USE_SIM_TIME {
            return RosValue::Boolean(false);
        }
        self.current()
            .and_then(|p| p.get(name).map(to_ros))
            .unwrap_or(RosValue::NotSet)
    }

    /// `current` with `changes` applied, type- and range-checked and validated.
    fn try_set(&self, changes: &[raw::Parameter]) -> Result<Option<Params>, String> {
        let mut next = self
            .current()
            .ok_or_else(|| "parameters unavailable".to_string())?;
        let mut any = false;
        for change in changes {
            let value = RosValue::from(change.value.clone());
            if change.name == USE_SIM_TIME {
                match value {
                    RosValue::Boolean(false) => continue,
                    _ => return Err("simulated time is not supported".into()),
                }
            }
            let value = from_ros(&value)
                .ok_or_else(|| format!("parameter '{}': unsupported value type", change.name))?;
            next.set(&change.name, value).map_err(|e| e.to_string())?;
            any = true;
        }
        if !any {
            return Ok(None);
        }
        next.check_ranges().map_err(|e| e.to_string())?;
        if let Some(validate) = &self.validate {
            validate(&next)?;
        }
        Ok(Some(next))
    }

    fn set(&self, changes: &[raw::Parameter]) -> raw::SetParametersResult {
        match self.try_set(changes) {
            Ok(next) => {
                if let Some(next) = next {
                    self.params.replace(next);
                }
                raw::SetParametersResult {
                    successful: true,
                    reason: String::new(),
                }
            }
            Err(reason) => raw::SetParametersResult {
                successful: false,
                reason,
            },
        }
    }

    fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .current()
            .map(|p| p.values().keys().cloned().collect())
            .unwrap_or_default();
        names.push(USE_SIM_TIME.into());
        names.sort();
        names
    }

    fn describe(&self, name: &str) -> raw::ParameterDescriptor {
        let mut d = raw::ParameterDescriptor {
            name: name.into(),
            r#type: raw::ParameterType::NOT_SET,
            description: String::new(),
            additional_constraints: String::new(),
            read_only: false,
            dynamic_typing: false,
            floating_point_range: Vec::new(),
            integer_range: Vec::new(),
        };
        if name == USE_SIM_TIME {
            d.r#type = raw::ParameterType::BOOL;
            d.description = "use simulated time (/clock)".into();
            d.additional_constraints = "only false is supported".into();
            return d;
        }
        let Some(params) = self.current() else {
            return d;
        };
        let Some(spec) = params.spec(name) else {
            return d;
        };
        d.r#type = RosValue::to_parameter_type_raw(&to_ros(&spec.default));
        d.description = spec.description.clone();
        match spec.range {
            Some(ParamRange::Double { from, to }) => {
                d.floating_point_range.push(raw::FloatingPointRange {
                    from_value: from,
                    to_value: to,
                    step: 0.0,
                })
            }
            Some(ParamRange::Integer { from, to }) => d.integer_range.push(raw::IntegerRange {
                from_value: from,
                to_value: to,
                step: 0,
            }),
            None => {}
        }
        d
    }
}

/// ListParameters as rclcpp answers it: without prefixes every name with fewer than
/// `depth` dots; with prefixes the names equal to one, or under `prefix.` with fewer than
/// `depth` further separators (the one after the prefix counted); `depth` 0: any depth.
/// The prefixes returned are the distinct namespaces (up to the last dot) of the names.
pub fn list_parameters(names: &[String], prefixes: &[String], depth: u64) -> ListParametersResult {
    let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
    let listed: Vec<String> = names
        .iter()
        .filter(|name| {
            if prefixes.is_empty() {
                return within(name);
            }
            prefixes.iter().any(|prefix| {
                *name == prefix
                    || name
                        .strip_prefix(prefix.as_str())
                        .filter(|rest| rest.starts_with('.'))
                        .is_some_and(within)
            })
        })
        .cloned()
        .collect();
    let namespaces: BTreeSet<String> = listed
        .iter()
        .filter_map(|n| n.rsplit_once('.').map(|(ns, _)| ns.to_string()))
        .collect();
    ListParametersResult {
        names: listed,
        prefixes: namespaces.into_iter().collect(),
    }
}

/// The QoS of rmw's service endpoints: reliable, volatile, keep last 10.
fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
        .history(History::KeepLast { depth: 10 })
}

/// A reply of more bytes than this (its CDR) may leave as DATA_FRAG submessages: RustDDS
/// fragments what does not fit one datagram of the reader's path (1452 bytes on an
/// Ethernet path, less the RTPS headers and the reply's inline QoS).
const MAY_FRAGMENT: usize = 1200;

/// How long a reply that may have been fragmented is given to be acknowledged.
const ACK_WAIT: Duration = Duration::from_millis(300);

/// The DDS writer of one service's replies.
///
/// RustDDS 0.15.1 writes a DATA_FRAG's inline QoS with one stray byte before it
/// (`DataFrag`'s `Writable::write_to` in messages/submessages/data_frag.rs serializes the
/// `Option<ParameterList>` itself, whose tag byte speedy writes). A reply carries its
/// request's identity in that inline QoS (PID_RELATED_SAMPLE_IDENTITY), so a reply that
/// needs fragmenting reaches no reader intact: Fast DDS drops every fragment, its reliable
/// reader waits for that sequence number for ever and takes no later reply of the writer
/// either. A reply that may have been fragmented and is not acknowledged within
/// [`ACK_WAIT`] is therefore given up with its writer: a new writer (a new GUID, which
/// readers match afresh) sends the later replies, so a client that lost one reply keeps
/// getting answers.
struct Replies<Resp: Message> {
    publisher: rustdds::Publisher,
    topic: rustdds::Topic,
    writer: DataWriter<Resp, CDRSerializerAdapter<Resp>>,
    what: String,
}

impl<Resp: Message> Replies<Resp> {
    fn new(context: &Context, topic: String, ty: &ServiceTypeName, what: &str) -> Result<Self> {
        let qos = QosPolicies::from(&service_qos());
        let dp = context.domain_participant();
        let fail = |e: String| anyhow!("{what}: reply writer: {e}");
        let publisher = dp
            .create_publisher(&qos)
            .map_err(|e| fail(format!("{e:?}")))?;
        let dds_type = format!(
            "{}::srv::dds_::{}_Response_",
            ty.package_name(),
            ty.type_name()
        );
        let topic = dp
            .create_topic(topic, dds_type, &qos, TopicKind::NoKey)
            .map_err(|e| fail(format!("{e:?}")))?;
        let writer = publisher
            .create_datawriter_no_key::<Resp, CDRSerializerAdapter<Resp>>(&topic, None)
            .map_err(|e| fail(format!("{e:?}")))?;
        Ok(Replies {
            publisher,
            topic,
            writer,
            what: what.into(),
        })
    }

    /// Sends `reply` to the request `id` (its identity in the inline QoS, as rmw does).
    fn send(&mut self, id: RmwRequestId, reply: Resp, log: &Logger) {
        let bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&reply)
            .map(|b| b.len() + 4)
            .unwrap_or(usize::MAX);
        let options = WriteOptionsBuilder::new()
            .source_timestamp(Timestamp::now())
            .related_sample_identity(SampleIdentity::from(id))
            .build();
        if let Err(e) = self.writer.write_with_options(reply, options) {
            log.warn(format!("{}: reply not sent: {e}", self.what));
            return;
        }
        if bytes > MAY_FRAGMENT
            && !matches!(self.writer.wait_for_acknowledgments(ACK_WAIT), Ok(true))
        {
            log.warn(format!(
                "{}: a reply of {bytes} bytes was not acknowledged (a reader that cannot \
                 take fragmented replies, see the README); later replies go out on a new writer",
                self.what
            ));
            match self
                .publisher
                .create_datawriter_no_key::<Resp, CDRSerializerAdapter<Resp>>(&self.topic, None)
            {
                Ok(w) => self.writer = w,
                Err(e) => log.warn(format!("{}: no new reply writer: {e:?}", self.what)),
            }
        }
    }
}

/// One service: a subscription to its requests (ros2-client's, so that the node's graph
/// lists the service) and our writer of its replies. Not ros2-client's `Server`: its own
/// reply writer would be a second writer of the replies, and rmw counts a service as
/// available only when its request readers and reply writers are as many.
struct Service<Req: Message, Resp: Message> {
    requests: Subscription<Req>,
    replies: Replies<Resp>,
}

fn server<Req, Resp>(
    node: &mut Node,
    context: &Context,
    fqn: &str,
    service: &str,
    ty: &str,
) -> Result<Service<Req, Resp>>
where
    Req: Message + 'static,
    Resp: Message + 'static,
{
    let what = format!("{fqn}/{service}");
    let fail = |e: String| anyhow!("service {what}: {e}");
    let name = Name::new(fqn, service).map_err(|e| fail(format!("{e:?}")))?;
    let ty = ServiceTypeName::new("rcl_interfaces", ty);
    let (ns, base) = fqn.rsplit_once('/').unwrap_or(("", fqn));
    let node_name = NodeName::new(if ns.is_empty() { "/" } else { ns }, base)
        .map_err(|e| fail(format!("{e:?}")))?;
    let topic = context
        .domain_participant()
        .create_topic(
            name.to_dds_name("rq", &node_name, "Request"),
            format!(
                "{}::srv::dds_::{}_Request_",
                ty.package_name(),
                ty.type_name()
            ),
            &QosPolicies::from(&service_qos()),
            TopicKind::NoKey,
        )
        .map_err(|e| fail(format!("{e:?}")))?;
    let requests = node
        .create_subscription::<Req>(&topic, Some(service_qos()))
        .map_err(|e| fail(format!("{e:?}")))?;
    let replies = Replies::new(
        context,
        name.to_dds_name("rr", &node_name, "Reply"),
        &ty,
        &what,
    )?;
    Ok(Service { requests, replies })
}

/// The identity of a request as rmw_fastrtps sends it: the related sample identity of
/// its inline QoS (the client's GUID and the request's number), else the request's own;
/// Fast DDS may leave the number unknown, then the request's own number stands.
fn request_id(info: &MessageInfo) -> RmwRequestId {
    let mut id = info.related_request_id().unwrap_or(RmwRequestId {
        writer_gid: info.publisher_gid(),
        sequence_number: info.sequence_number(),
    });
    if id.sequence_number == i64::from(SequenceNumber::UNKNOWN) {
        id.sequence_number = info.sequence_number();
    }
    id
}

/// Answers every pending request of one service.
fn serve<Req, Resp>(
    service: &mut Service<Req, Resp>,
    log: &Logger,
    what: &str,
    answer: impl Fn(Req) -> Resp,
) where
    Req: Message + 'static,
    Resp: Message + 'static,
{
    loop {
        match service.requests.take() {
            Ok(Some((req, info))) => service.replies.send(request_id(&info), answer(req), log),
            Ok(None) => break,
            Err(e) => {
                log.warn(format!("{what}: bad request: {e:?}"));
                break;
            }
        }
    }
}

/// Creates the six services of the node named `fqn` and starts serving them.
pub fn start(
    node: &mut Node,
    context: &Context,
    fqn: &str,
    params: SharedParams,
    validate: Option<Validate>,
    log: Logger,
) -> Result<ParamServices> {
    let mut get = server::<GetParametersRequest, GetParametersResponse>(
        node,
        context,
        fqn,
        "get_parameters",
        "GetParameters",
    )?;
    let mut types = server::<GetParameterTypesRequest, GetParameterTypesResponse>(
        node,
        context,
        fqn,
        "get_parameter_types",
        "GetParameterTypes",
    )?;
    let mut set = server::<SetParametersRequest, SetParametersResponse>(
        node,
        context,
        fqn,
        "set_parameters",
        "SetParameters",
    )?;
    let mut atomic = server::<SetParametersRequest, SetParametersAtomicallyResponse>(
        node,
        context,
        fqn,
        "set_parameters_atomically",
        "SetParametersAtomically",
    )?;
    let mut list = server::<ListParametersRequest, ListParametersResponse>(
        node,
        context,
        fqn,
        "list_parameters",
        "ListParameters",
    )?;
    let mut describe = server::<DescribeParametersRequest, DescribeParametersResponse>(
        node,
        context,
        fqn,
        "describe_parameters",
        "DescribeParameters",
    )?;
    let mut poll = Poll::new().map_err(|e| anyhow!("cannot create a poller: {e}"))?;
    {
        let r = poll.registry();
        let watch = |e: std::io::Error| anyhow!("cannot watch the parameter services: {e}");
        r.register(&mut get.requests, Token(0), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut types.requests, Token(1), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut set.requests, Token(2), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut atomic.requests, Token(3), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut list.requests, Token(4), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut describe.requests, Token(5), Interest::READABLE)
            .map_err(watch)?;
    }
    let state = State { params, validate };
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("param-services".into())
            .spawn(move || {
                let mut events = Events::with_capacity(8);
                while !stop.load(Ordering::Acquire) {
                    // An interrupted poll (a signal) simply returns early.
                    let _ = poll.poll(&mut events, Some(TICK));
                    serve(&mut get, &log, "get_parameters", |req| {
                        GetParametersResponse {
                            values: req
                                .names
                                .iter()
                                .map(|n| raw::ParameterValue::from(state.value(n)))
                                .collect(),
                        }
                    });
                    serve(&mut types, &log, "get_parameter_types", |req| {
                        GetParameterTypesResponse {
                            values: req
                                .names
                                .iter()
                                .map(|n| RosValue::to_parameter_type_raw(&state.value(n)))
                                .collect(),
                        }
                    });
                    serve(&mut set, &log, "set_parameters", |req| {
                        SetParametersResponse {
                            results: req
                                .parameter
                                .iter()
                                .map(|p| state.set(std::slice::from_ref(p)))
                                .collect(),
                        }
                    });
                    serve(&mut atomic, &log, "set_parameters_atomically", |req| {
                        SetParametersAtomicallyResponse {
                            result: state.set(&req.parameter),
                        }
                    });
                    serve(&mut list, &log, "list_parameters", |req| {
                        ListParametersResponse {
                            result: list_parameters(&state.names(), &req.prefixes, req.depth),
                        }
                    });
                    serve(&mut describe, &log, "describe_parameters", |req| {
                        DescribeParametersResponse {
                            values: req.names.iter().map(|n| state.describe(n)).collect(),
                        }
                    });
                }
            })
            .map_err(|e| anyhow!("cannot start the parameter services: {e}"))?
    };
    Ok(ParamServices {
        stop,
        thread: Some(thread),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        ["a", "b.c", "b.d.e", "use_sim_time"]
            .map(String::from)
            .to_vec()
    }

    #[test]
    fn list_follows_prefixes_and_depth() {
        let all = list_parameters(&names(), &[], 0);
        assert_eq!(all.names, names());
        assert_eq!(all.prefixes, ["b", "b.d"]);
        assert_eq!(
            list_parameters(&names(), &[], 1).names,
            ["a", "use_sim_time"]
        );
        assert_eq!(
            list_parameters(&names(), &[], 2).names,
            ["a", "b.c", "use_sim_time"]
        );
        let b = ["b".to_string()];
        assert_eq!(list_parameters(&names(), &b, 0).names, ["b.c", "b.d.e"]);
        assert!(list_parameters(&names(), &b, 1).names.is_empty());
        assert_eq!(list_parameters(&names(), &b, 2).names, ["b.c"]);
        assert!(list_parameters(&names(), &["x".into()], 0).names.is_empty());
    }
}

/// The declared ranges agree with the stages' own checks: every range's bounds build the
/// stage, every default lies in its range, and every name in a range table is declared.
#[cfg(test)]
mod range_tests {
    use crate::params::{ParamRange, ParamSpec, ParamValue, Params};

    fn check(
        specs: &[ParamSpec],
        table: &[(&str, ParamRange)],
        base: &[(&str, ParamValue)],
        build: impl Fn(&Params) -> Result<(), String>,
    ) {
        for (name, _) in table {
            assert!(
                specs.iter().any(|s| s.name == *name),
                "{name} is not declared"
            );
        }
        let resolve = || {
            let mut p = Params::resolve(specs, "/n", "n", &[], &[]).expect("defaults resolve");
            for (n, v) in base {
                p.set(n, v.clone()).expect("base value");
            }
            p
        };
        for spec in specs {
            let Some(range) = spec.range else { continue };
            assert!(
                range.contains(&spec.default),
                "{}: default outside {range}",
                spec.name
            );
            let bounds = match range {
                ParamRange::Integer { from, to } => {
                    [ParamValue::Integer(from), ParamValue::Integer(to)]
                }
                ParamRange::Double { from, to } => {
                    [ParamValue::Double(from), ParamValue::Double(to)]
                }
            };
            for b in bounds {
                let mut p = resolve();
                p.set(&spec.name, b.clone())
                    .expect("a bound is in the range");
                if let Err(e) = build(&p) {
                    panic!(
                        "{} = {b}: the range allows it, the stage refuses it: {e}",
                        spec.name
                    );
                }
            }
        }
    }

    #[test]
    fn camera_ranges_agree_with_the_driver() {
        let info = crate::camera::driver::info();
        check(&info.params, &crate::camera::driver::RANGES, &[], |p| {
            crate::camera::driver::build_dds(p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
    }

    #[test]
    fn filter_ranges_agree_with_the_filter() {
        let all = ParamValue::StringArray(
            [
                "crop",
                "statistical_outlier",
                "radius_outlier",
                "voxel_grid",
                "octree_reduction",
                "grid_knn_denoise",
            ]
            .map(String::from)
            .to_vec(),
        );
        check(
            &crate::filter::param_specs(),
            &crate::filter::RANGES,
            &[("chain", all)],
            |p| {
                crate::filter::Chain::from_params(p)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            },
        );
    }

    #[test]
    fn segmenter_ranges_agree_with_the_segmenter() {
        check(
            &crate::segment::param_specs(),
            &crate::segment::RANGES,
            &[],
            |p| {
                crate::segment::SegmentParams::from_params(p)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            },
        );
    }
}
