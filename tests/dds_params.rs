//! A node's parameters over DDS, through the rcl_interfaces services `ros2 param` uses:
//! get returns the resolved values, set is type-checked and validated by the node, and an
//! accepted set rebuilds the node's stage.

use ros2_client::parameters::raw::ParameterType;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParametersRequest,
    GetParametersResponse, ListParametersRequest, ListParametersResponse, SetParametersRequest,
    SetParametersResponse,
};
use ros2_client::{
    Context, ContextOptions, Name, Node, NodeName, NodeOptions, Parameter, ParameterValue,
    QosProfile, ServiceMapping, ServiceTypeName,
};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const FILTER: &str = env!("CARGO_BIN_EXE_filter");
const LIMIT: Duration = Duration::from_secs(30);

/// Runs an async call on its own thread and waits for it at most `LIMIT`.
fn bounded<T: Send + 'static>(f: impl std::future::Future<Output = T> + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(futures::executor::block_on(f));
    });
    rx.recv_timeout(LIMIT)
        .expect("service call finished in time")
}

struct Filter {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Filter {
    fn start(domain: &str) -> Filter {
        let mut child = Command::new(FILTER)
            .args(["--ros-args", "-p", "crop.max_z:=3.0", "-p", "chain:=[crop]"])
            .env("ROS_DOMAIN_ID", domain)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("filter starts");
        let stderr = child.stderr.take().expect("piped");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Filter { child, lines }
    }

    fn wait_for_line(&self, needle: &str) -> String {
        let deadline = Instant::now() + LIMIT;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) if line.contains(needle) => return line,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!("the filter never logged '{needle}'");
    }
}

impl Drop for Filter {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn client_node(domain: u16) -> Node {
    let context =
        Context::with_options(ContextOptions::new().domain_id(domain)).expect("joins the domain");
    let mut node = context
        .new_node(
            NodeName::new("/", &format!("param_client_{}", std::process::id())).expect("name"),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("node");
    let spinner = node.spinner().expect("spinner");
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
    node
}

#[test]
fn parameters_are_served_checked_and_applied() {
    let domain_id = 200 + (std::process::id() % 20) as u16;
    let filter = Filter::start(&domain_id.to_string());
    filter.wait_for_line("up on domain");
    let mut node = client_node(domain_id);
    let qos = QosProfile::publisher_default();
    let service = |name: &str| Name::new("/barn/filter", name).expect("service name");

    let get = node
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &service("get_parameters"),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            qos.clone(),
            qos.clone(),
        )
        .expect("get client");
    let set = node
        .create_client::<SetParametersRequest, SetParametersResponse>(
            ServiceMapping::Enhanced,
            &service("set_parameters"),
            &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            qos.clone(),
            qos,
        )
        .expect("set client");
    let node = std::sync::Arc::new(node);

    let (n, g) = (node.clone(), std::sync::Arc::new(get));
    let values = bounded(async move {
        g.wait_for_service(&n).await;
        g.async_call_service(GetParametersRequest {
            names: vec!["crop.max_z".into(), "chain".into(), "crop.min_x".into()],
        })
        .await
    })
    .expect("get_parameters answers");
    let values: Vec<ParameterValue> = values
        .values
        .into_iter()
        .map(ParameterValue::from)
        .collect();
    assert_eq!(
        values,
        vec![
            ParameterValue::Double(3.0),
            ParameterValue::StringArray(vec!["crop".into()]),
            ParameterValue::Double(-1.25),
        ]
    );

    let set = std::sync::Arc::new(set);
    let call_set = |name: &str, value: ParameterValue| {
        let (n, s) = (node.clone(), set.clone());
        let request = SetParametersRequest {
            parameter: vec![Parameter {
                name: name.into(),
                value,
            }
            .into()],
        };
        let response = bounded(async move {
            s.wait_for_service(&n).await;
            s.async_call_service(request).await
        })
        .expect("set_parameters answers");
        let r = response.results.into_iter().next().expect("one result");
        (r.successful, r.reason)
    };

    let (ok, reason) = call_set("crop.max_z", ParameterValue::String("high".into()));
    assert!(!ok, "a string for a double is refused");
    assert!(reason.contains("crop.max_z"), "{reason}");
    let (ok, reason) = call_set("crop.min_z", ParameterValue::Double(9.0));
    assert!(!ok, "min above max is refused by the node's own check");
    assert!(reason.contains("crop.min_z"), "{reason}");
    let (ok, reason) = call_set("crop.max_z", ParameterValue::Double(2.2));
    assert!(ok, "{reason}");
    filter.wait_for_line("parameters changed: worker rebuilt");
}

#[test]
fn descriptions_ranges_and_names_are_served() {
    let domain_id = 148 + (std::process::id() % 4) as u16;
    let filter = Filter::start(&domain_id.to_string());
    filter.wait_for_line("up on domain");
    let mut node = client_node(domain_id);
    let qos = QosProfile::publisher_default();
    let service = |name: &str| Name::new("/barn/filter", name).expect("service name");
    let describe = node
        .create_client::<DescribeParametersRequest, DescribeParametersResponse>(
            ServiceMapping::Enhanced,
            &service("describe_parameters"),
            &ServiceTypeName::new("rcl_interfaces", "DescribeParameters"),
            qos.clone(),
            qos.clone(),
        )
        .expect("describe client");
    let list = node
        .create_client::<ListParametersRequest, ListParametersResponse>(
            ServiceMapping::Enhanced,
            &service("list_parameters"),
            &ServiceTypeName::new("rcl_interfaces", "ListParameters"),
            qos.clone(),
            qos,
        )
        .expect("list client");
    let node = std::sync::Arc::new(node);

    let n = node.clone();
    let described = bounded(async move {
        describe.wait_for_service(&n).await;
        describe
            .async_call_service(DescribeParametersRequest {
                names: vec![
                    "voxel_grid.leaf_size".into(),
                    "statistical_outlier.mean_k".into(),
                    "crop.negative".into(),
                    "no_such_parameter".into(),
                ],
            })
            .await
    })
    .expect("describe_parameters answers")
    .values;
    assert_eq!(described.len(), 4);
    let leaf = &described[0];
    assert_eq!(leaf.name, "voxel_grid.leaf_size");
    assert_eq!(leaf.r#type, ParameterType::DOUBLE);
    assert!(
        leaf.description.starts_with("voxel side"),
        "{}",
        leaf.description
    );
    assert!(!leaf.read_only);
    assert_eq!(leaf.floating_point_range.len(), 1);
    assert_eq!(leaf.floating_point_range[0].from_value, 0.0001);
    assert!(leaf.integer_range.is_empty());
    let mean_k = &described[1];
    assert_eq!(mean_k.r#type, ParameterType::INTEGER);
    assert_eq!(mean_k.integer_range.len(), 1);
    assert_eq!(mean_k.integer_range[0].from_value, 1);
    let negative = &described[2];
    assert_eq!(negative.r#type, ParameterType::BOOL);
    assert!(negative.floating_point_range.is_empty() && negative.integer_range.is_empty());
    assert_eq!(described[3].r#type, ParameterType::NOT_SET);

    let n = node.clone();
    let listed = bounded(async move {
        list.wait_for_service(&n).await;
        list.async_call_service(ListParametersRequest {
            prefixes: vec!["crop".into()],
            depth: 0,
        })
        .await
    })
    .expect("list_parameters answers")
    .result;
    assert!(listed.names.contains(&"crop.max_z".to_string()));
    assert!(listed.names.iter().all(|n| n.starts_with("crop.")));
    assert_eq!(listed.prefixes, vec!["crop".to_string()]);
}

/// Runs an async call on its own thread and waits for it at most `limit` (None past it).
fn within<T: Send + 'static>(
    limit: Duration,
    f: impl std::future::Future<Output = T> + Send + 'static,
) -> Option<T> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(futures::executor::block_on(f));
    });
    rx.recv_timeout(limit).ok()
}

/// A reply too large for one datagram goes out fragmented, and the DDS layer (RustDDS
/// 0.15.1) writes fragments with inline QoS that no reader takes (see
/// src/node/param_services.rs). Whether or not the reply of every parameter arrives, the
/// client must be answered afterwards: the lost reply must not stall its reader.
#[test]
fn a_client_is_answered_after_a_large_reply() {
    let domain_id = 99;
    let filter = Filter::start(&domain_id.to_string());
    filter.wait_for_line("up on domain");
    let mut node = client_node(domain_id);
    let qos = QosProfile::publisher_default();
    let service = |name: &str| Name::new("/barn/filter", name).expect("service name");
    let list = node
        .create_client::<ListParametersRequest, ListParametersResponse>(
            ServiceMapping::Enhanced,
            &service("list_parameters"),
            &ServiceTypeName::new("rcl_interfaces", "ListParameters"),
            qos.clone(),
            qos.clone(),
        )
        .expect("list client");
    let get = node
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &service("get_parameters"),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            qos.clone(),
            qos,
        )
        .expect("get client");
    let node = std::sync::Arc::new(node);
    let (n, l) = (node.clone(), std::sync::Arc::new(list));
    let names = bounded(async move {
        l.wait_for_service(&n).await;
        l.async_call_service(ListParametersRequest {
            prefixes: vec![],
            depth: 0,
        })
        .await
    })
    .expect("list_parameters answers")
    .result
    .names;
    let get = std::sync::Arc::new(get);
    let all = names.clone();
    let (n, g) = (node.clone(), get.clone());
    let large = within(Duration::from_secs(3), async move {
        g.wait_for_service(&n).await;
        g.async_call_service(GetParametersRequest { names: all })
            .await
    });
    let lost = large.is_none();
    if let Some(reply) = large {
        let reply = reply.expect("get_parameters answers");
        assert_eq!(reply.values.len(), names.len());
        let bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&reply)
            .expect("serializes")
            .len();
        eprintln!(
            "the reply of all {} names ({bytes} bytes) arrived",
            names.len()
        );
    }
    for _ in 0..3 {
        let (n, g) = (node.clone(), get.clone());
        let reply = within(LIMIT, async move {
            g.wait_for_service(&n).await;
            g.async_call_service(GetParametersRequest {
                names: vec!["crop.max_z".into()],
            })
            .await
        })
        .expect("a small request is answered after the large one")
        .expect("get_parameters answers");
        assert_eq!(
            reply
                .values
                .into_iter()
                .map(ParameterValue::from)
                .collect::<Vec<_>>(),
            vec![ParameterValue::Double(3.0)]
        );
    }
    if lost {
        filter.wait_for_line("later replies go out on a new writer");
    }
}
