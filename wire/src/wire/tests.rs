use super::*;

#[test]
fn names() {
    assert_eq!(
        service_name(0xdead_beef, Topic::Tick),
        "quadpipe/v1/00000000deadbeef/tick"
    );
    assert_eq!(
        event_service_name(1, Topic::Command),
        "quadpipe/v1/0000000000000001/command/wake"
    );
    assert_eq!(node_name(1, "plant"), "quadpipe-v1-0000000000000001-plant");
}

#[test]
fn layout_sizes() {
    assert_eq!(core::mem::size_of::<Header>(), 72);
    assert_eq!(core::mem::size_of::<TickMsg>(), 72 + 8 + 32);
    assert_eq!(core::mem::size_of::<MeasurementMsg>(), 72 + 8 * 35);
    assert_eq!(
        core::mem::size_of::<EstimateMsg>(),
        72 + 8 * (18 + ESTIMATOR_STATE_LEN)
    );
    assert_eq!(
        core::mem::size_of::<CommandMsg>(),
        72 + 8 * (13 + CONTROLLER_STATE_LEN)
    );
}

#[test]
fn type_names_carry_version() {
    let v = format!("quadpipe.v{PROTOCOL_VERSION}.");
    unsafe {
        for n in [
            <Header as ZeroCopySend>::type_name(),
            <TickMsg as ZeroCopySend>::type_name(),
            <MeasurementMsg as ZeroCopySend>::type_name(),
            <EstimateMsg as ZeroCopySend>::type_name(),
            <CommandMsg as ZeroCopySend>::type_name(),
            <TelemetryMsg as ZeroCopySend>::type_name(),
        ] {
            assert!(n.starts_with(&v), "{n} lacks {v}");
        }
    }
}

#[test]
fn limits_admit_exactly_the_runs_processes() {
    let plain = RunLimits::default();
    let swap = RunLimits {
        controllers: 2,
        orchestrator_commands: true,
    };
    // command: plant, estimator, orchestrator (+ a stand-by controller).
    assert_eq!(Topic::Command.max_subscribers(&plain), 3);
    assert_eq!(Topic::Command.max_subscribers(&swap), 4);
    assert_eq!(Topic::Command.max_publishers(&plain), 1);
    assert_eq!(Topic::Command.max_publishers(&swap), 3);
    for t in Topic::ALL {
        // Every node holds a publisher or a subscriber, or both (the orchestrator
        // re-sending a command also subscribes): never more nodes than ports.
        assert!(
            t.max_nodes(&swap) <= t.max_publishers(&swap) + t.max_subscribers(&swap),
            "{t:?}"
        );
    }
    assert!(Topic::Telemetry.lossy() && !Topic::Command.lossy());
}

#[test]
fn a_header_of_another_run_or_protocol_is_refused() {
    let mut h = Header::new(who::PLANT, 7, 3, 0.003);
    assert_eq!(h.check(7), Ok(()));
    assert_eq!(
        h.check(8),
        Err(HeaderError::Run {
            tick: 3,
            theirs: 7,
            ours: 8
        })
    );
    h.protocol = PROTOCOL_VERSION + 1;
    let e = h.check(7).expect_err("another protocol");
    assert!(
        matches!(e, HeaderError::Protocol { tick: 3, theirs } if theirs == PROTOCOL_VERSION + 1)
    );
    assert!(
        e.to_string()
            .contains(&format!("v{}", PROTOCOL_VERSION + 1)),
        "{e}"
    );
}

#[test]
fn monotonic_advances() {
    let a = monotonic_ns();
    let b = monotonic_ns();
    assert!(a > 0 && b >= a);
}
