use super::*;

/// A profile in callgrind's format: compressed names, a generic `send`
/// with two instances (ids 3 and 4), inlined code of another file (`fi=`),
/// a recursive call, and a call whose cost counts to its caller.
const PROFILE: &str = "\
version: 1
creator: callgrind-3.19.0
positions: line
events: Ir
summary: 9000

ob=(1) /bin/plant
fl=(1) /src/wire/src/stage/serve.rs
fn=(1) quad_wire::stage::serve::compute
10 100
fi=(2) /src/plant/src/lib.rs
+2 50
fe=(1)
cfn=(2) quad_plant::Plant::advance
calls=2 5
12 1000
fn=(2)
5 1000
cfn=(2)
calls=1 5
5 400
fl=(3) /src/wire/src/transport/ports.rs
fn=(3) quad_wire::transport::ports::Outbox<T>::send
20 300
fn=(4) quad_wire::transport::ports::Outbox<T>::send
20 200
fn=(5) quad_wire::stage::serve::compute_command
30 7
fn=(3)
21 1

totals: 9000
";

#[test]
fn inclusive_counts_add_own_lines_and_calls_but_not_recursion() {
    let c = inclusive_counts(PROFILE);
    // 100 + 50 (inlined from lib.rs) + the call's 1000.
    assert_eq!(c["quad_wire::stage::serve::compute"], 1150);
    // Its own 1000; the recursive call's 400 is inside it already.
    assert_eq!(c["quad_plant::Plant::advance"], 1000);
    // Both instances, and a block reopened by id.
    assert_eq!(c["quad_wire::transport::ports::Outbox<T>::send"], 501);
    assert_eq!(c["quad_wire::stage::serve::compute_command"], 7);
    assert_eq!(c.len(), 4);
}

fn profiles(compute: u64) -> BTreeMap<String, BTreeMap<String, u64>> {
    ["plant", "estimator", "controller"]
        .iter()
        .map(|p| {
            let mut c = inclusive_counts(PROFILE);
            c.insert("quad_wire::stage::serve::compute".into(), compute);
            c.insert("quad_wire::stage::serve::compute_command".into(), 3_600_000);
            c.insert(
                "quad_wire::transport::ports::Inbox<T>::try_recv".into(),
                3_517_919,
            );
            if *p != "plant" {
                c.remove("quad_wire::stage::serve::compute_command");
            }
            (p.to_string(), c)
        })
        .collect()
}

fn report(compute: u64) -> CostReport {
    CostReport {
        version: COST_VERSION,
        build: "test".into(),
        flight: [("scenario".to_string(), "B".to_string())].into(),
        ticks: 1000,
        valgrind: "valgrind-3.19.0".into(),
        command: "test".into(),
        lines: lines(1000, &profiles(compute)).expect("every function"),
    }
}

#[test]
fn lines_are_per_tick_and_name_what_is_missing() {
    let r = report(2_000_000);
    let plant = &r.lines[0];
    assert_eq!(plant.name, "compute.plant");
    assert_eq!(plant.instructions, 5_600_000);
    assert!((plant.per_tick - 5_600.0).abs() < 1e-9);
    assert_eq!(r.lines[1].instructions, 2_000_000, "no compute_command");
    let mut p = profiles(1);
    p.get_mut("estimator")
        .expect("estimator")
        .remove("quad_wire::transport::ports::Outbox<T>::send");
    assert_eq!(
        lines(1000, &p),
        Err(CostError::MissingFunction {
            line: "send.estimator".into(),
            process: "estimator".into(),
            function: "quad_wire::transport::ports::Outbox<T>::send".into(),
        })
    );
    p.remove("controller");
    assert!(matches!(
        lines(1000, &p),
        Err(CostError::MissingFunction { .. } | CostError::MissingProcess(_))
    ));
    assert_eq!(lines(0, &profiles(1)), Err(CostError::NoTicks));
}

#[test]
fn the_same_counts_are_same_and_two_percent_more_is_slower() {
    let base = report(2_000_000);
    let rows = compare(&base, &report(2_000_000), 0.01).expect("comparable");
    assert!(rows
        .iter()
        .all(|r| matches!(r.verdict, CostVerdict::Same | CostVerdict::Diagnostic)));
    assert_eq!(
        rows.iter()
            .filter(|r| r.verdict == CostVerdict::Diagnostic)
            .count(),
        6,
        "the send and receive lines are not gated"
    );
    // 2 % more compute in the plant's step: 5.6 M -> 5.712 M.
    let slow = report(2_112_000);
    let rows = compare(&base, &slow, 0.01).expect("comparable");
    let slower: Vec<&str> = rows
        .iter()
        .filter(|r| r.verdict == CostVerdict::Slower)
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(slower.len(), 3, "every stage's compute: {slower:?}");
    assert!(slower.contains(&"compute.plant"));
    let x = junit(&rows, "cost");
    assert_eq!(x.matches("<testcase").count(), 3);
    assert_eq!(x.matches("<failure").count(), 3);
    assert!(markdown(&rows, 0.01).contains("| compute.plant | 5600.0 | 5712.0 |"));
    // Within a 6 % threshold (the other stages, without compute_command, grew 5.6 %) it is the same.
    assert!(compare(&base, &slow, 0.06)
        .expect("comparable")
        .iter()
        .all(|r| r.verdict != CostVerdict::Slower));
}

#[test]
fn reports_of_different_flights_are_refused() {
    let base = report(1);
    let mut other = report(1);
    other.flight.insert("scenario".into(), "A".into());
    assert!(matches!(
        compare(&base, &other, 0.01),
        Err(CostError::DifferentRuns(_))
    ));
    other = report(1);
    other.version = 99;
    assert_eq!(
        compare(&base, &other, 0.01),
        Err(CostError::Version { found: 99 })
    );
}
