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
use ros2_client::parameters::raw;
use ros2_client::qos::{History, WhenFull};
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Message, Name, Node, ParameterValue as RosValue, QosProfile, Server, ServiceMapping,
    ServiceTypeName,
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

fn server<Req, Resp>(
    node: &mut Node,
    fqn: &str,
    service: &str,
    ty: &str,
) -> Result<Server<Req, Resp>>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    let name = Name::new(fqn, service).map_err(|e| anyhow!("service {fqn}/{service}: {e:?}"))?;
    node.create_server(
        ServiceMapping::Enhanced,
        &name,
        &ServiceTypeName::new("rcl_interfaces", ty),
        service_qos(),
        service_qos(),
    )
    .map_err(|e| anyhow!("service {fqn}/{service}: {e:?}"))
}

/// Answers every pending request of one server.
fn serve<Req, Resp>(
    server: &Server<Req, Resp>,
    log: &Logger,
    what: &str,
    answer: impl Fn(Req) -> Resp,
) where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    loop {
        match server.receive_request() {
            Ok(Some((id, req))) => {
                if let Err(e) = server.send_response(id, answer(req)) {
                    log.warn(format!("{what}: reply not sent: {e:?}"));
                }
            }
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
    fqn: &str,
    params: SharedParams,
    validate: Option<Validate>,
    log: Logger,
) -> Result<ParamServices> {
    let mut get = server::<GetParametersRequest, GetParametersResponse>(
        node,
        fqn,
        "get_parameters",
        "GetParameters",
    )?;
    let mut types = server::<GetParameterTypesRequest, GetParameterTypesResponse>(
        node,
        fqn,
        "get_parameter_types",
        "GetParameterTypes",
    )?;
    let mut set = server::<SetParametersRequest, SetParametersResponse>(
        node,
        fqn,
        "set_parameters",
        "SetParameters",
    )?;
    let mut atomic = server::<SetParametersRequest, SetParametersAtomicallyResponse>(
        node,
        fqn,
        "set_parameters_atomically",
        "SetParametersAtomically",
    )?;
    let mut list = server::<ListParametersRequest, ListParametersResponse>(
        node,
        fqn,
        "list_parameters",
        "ListParameters",
    )?;
    let mut describe = server::<DescribeParametersRequest, DescribeParametersResponse>(
        node,
        fqn,
        "describe_parameters",
        "DescribeParameters",
    )?;
    let mut poll = Poll::new().map_err(|e| anyhow!("cannot create a poller: {e}"))?;
    {
        let r = poll.registry();
        let watch = |e: std::io::Error| anyhow!("cannot watch the parameter services: {e}");
        r.register(&mut get, Token(0), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut types, Token(1), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut set, Token(2), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut atomic, Token(3), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut list, Token(4), Interest::READABLE)
            .map_err(watch)?;
        r.register(&mut describe, Token(5), Interest::READABLE)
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
                    serve(&get, &log, "get_parameters", |req| GetParametersResponse {
                        values: req
                            .names
                            .iter()
                            .map(|n| raw::ParameterValue::from(state.value(n)))
                            .collect(),
                    });
                    serve(&types, &log, "get_parameter_types", |req| {
                        GetParameterTypesResponse {
                            values: req
                                .names
                                .iter()
                                .map(|n| RosValue::to_parameter_type_raw(&state.value(n)))
                                .collect(),
                        }
                    });
                    serve(&set, &log, "set_parameters", |req| SetParametersResponse {
                        results: req
                            .parameter
                            .iter()
                            .map(|p| state.set(std::slice::from_ref(p)))
                            .collect(),
                    });
                    serve(&atomic, &log, "set_parameters_atomically", |req| {
                        SetParametersAtomicallyResponse {
                            result: state.set(&req.parameter),
                        }
                    });
                    serve(&list, &log, "list_parameters", |req| {
                        ListParametersResponse {
                            result: list_parameters(&state.names(), &req.prefixes, req.depth),
                        }
                    });
                    serve(&describe, &log, "describe_parameters", |req| {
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
