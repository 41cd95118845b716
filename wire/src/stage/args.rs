//! The command line every stage takes, and the protocol refusal's exit code.

use crate::transport::{WaitStrategy, WakeEvent};
use crate::wire::PROTOCOL_VERSION;

use super::StageError;

/// A stage of another protocol version exits with this code plus its version
/// (e.g. 162 for a v2 stage), so that the orchestrator can name both versions.
pub const PROTOCOL_EXIT_BASE: u8 = 160;

/// The protocol version a stage claims by its exit code (see [`PROTOCOL_EXIT_BASE`]),
/// if the code is one of a protocol refusal.
pub fn protocol_of_exit(code: i32) -> Option<u32> {
    let base = i32::from(PROTOCOL_EXIT_BASE);
    (base < code && code <= 255).then(|| (code - base) as u32)
}

/// Command-line arguments every stage takes.
#[derive(Debug, Clone, PartialEq)]
pub struct StageArgs {
    /// Run id (hex on the command line).
    pub run_id: u64,
    /// How to wait for the input (`--wait`).
    pub wait: WaitStrategy,
    /// Core to pin this process to.
    pub core: Option<usize>,
    /// Whether this stage's output must wake its receiver (false when the
    /// receiver spins: saves a syscall per sample).
    pub notify: bool,
    /// SCHED_FIFO priority to take, when permitted (see [`crate::rt`]).
    pub rt_priority: Option<u32>,
    /// Lock this process's memory, when permitted.
    pub mlock: bool,
    /// The run's wake-up event (`--event socket|futex`, default socket: a
    /// program that does not know the option is only ever started with socket).
    pub event: WakeEvent,
}

/// The stage options that take a value (the argument after them). Their
/// names, and those of [`FLAGS`], are reserved: a stage's own arguments
/// (see [`StageArgs::parse_with_user`]) cannot use them.
pub const WITH_VALUE: [&str; 6] = [
    "--run-id",
    "--wait",
    "--core",
    "--rt-priority",
    "--event",
    "--protocol",
];

/// The stage options without a value.
pub const FLAGS: [&str; 2] = ["--no-notify", "--mlock"];

/// `args` split into the stage options (each of [`WITH_VALUE`] with the
/// argument after it, when there is one) and the rest, both in order.
/// Nothing is validated here. The Python SDK splits the same way.
pub fn split_args<I: IntoIterator<Item = String>>(args: I) -> (Vec<String>, Vec<String>) {
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        if WITH_VALUE.contains(&a.as_str()) {
            ours.push(a);
            ours.extend(it.next());
        } else if FLAGS.contains(&a.as_str()) {
            ours.push(a);
        } else {
            theirs.push(a);
        }
    }
    (ours, theirs)
}

impl StageArgs {
    /// Parse `--run-id HEX --wait S [--core N] [--no-notify] [--rt-priority P]
    /// [--mlock] [--event socket|futex] [--protocol V]` from
    /// `args` (without the program name). `--protocol` other than this
    /// process's [`PROTOCOL_VERSION`] is refused with [`StageError::Protocol`];
    /// anything else that is wrong, an argument that is not a stage option
    /// included, with [`StageError::Args`].
    pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<Self, StageError> {
        let (parsed, user) = Self::parse_with_user(args)?;
        match user.first() {
            Some(other) => Err(StageError::Args(format!("unknown argument `{other}`"))),
            None => Ok(parsed),
        }
    }

    /// [`StageArgs::parse`] for a stage that takes arguments of its own:
    /// every argument that is not a stage option (see [`split_args`]) is
    /// returned, in order, for the stage to parse, e.g. `["--kp", "30"]` of
    /// `--controller-cmd "my-controller --kp 30"`.
    pub fn parse_with_user<I: IntoIterator<Item = String>>(
        args: I,
    ) -> Result<(Self, Vec<String>), StageError> {
        let (ours, user) = split_args(args);
        let parsed = Self::parse_inner(ours).map_err(|e| match e {
            ArgsOrProtocol::Args(s) => StageError::Args(s),
            ArgsOrProtocol::Protocol(theirs) => StageError::Protocol {
                ours: PROTOCOL_VERSION,
                theirs,
            },
        })?;
        Ok((parsed, user))
    }

    fn parse_inner<I: IntoIterator<Item = String>>(args: I) -> Result<Self, ArgsOrProtocol> {
        let mut run_id = None;
        let mut wait = WaitStrategy::Block;
        let mut core = None;
        let mut notify = true;
        let mut rt_priority = None;
        let mut mlock = false;
        let mut event = WakeEvent::Socket;
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut val = |name: &str| {
                it.next()
                    .ok_or_else(|| ArgsOrProtocol::Args(format!("{name} needs a value")))
            };
            match a.as_str() {
                "--run-id" => {
                    let v = val("--run-id")?;
                    run_id = Some(
                        u64::from_str_radix(v.trim_start_matches("0x"), 16)
                            .map_err(|e| format!("--run-id {v}: {e}"))?,
                    );
                }
                "--wait" => wait = val("--wait")?.parse()?,
                "--core" => {
                    let v = val("--core")?;
                    core = Some(v.parse().map_err(|e| format!("--core {v}: {e}"))?);
                }
                "--no-notify" => notify = false,
                "--rt-priority" => {
                    let v = val("--rt-priority")?;
                    let p: u32 = v.parse().map_err(|e| format!("--rt-priority {v}: {e}"))?;
                    if !(1..=99).contains(&p) {
                        return Err(
                            format!("--rt-priority {v}: a SCHED_FIFO priority is 1..=99").into(),
                        );
                    }
                    rt_priority = Some(p);
                }
                "--mlock" => mlock = true,
                "--event" => event = val("--event")?.parse()?,
                "--protocol" => {
                    let v = val("--protocol")?;
                    let theirs: u32 = v.parse().map_err(|e| format!("--protocol {v}: {e}"))?;
                    if theirs != PROTOCOL_VERSION {
                        return Err(ArgsOrProtocol::Protocol(theirs));
                    }
                }
                other => return Err(format!("unknown argument `{other}`").into()),
            }
        }
        Ok(Self {
            run_id: run_id.ok_or_else(|| "--run-id is required".to_string())?,
            wait,
            core,
            notify,
            rt_priority,
            mlock,
            event,
        })
    }

    /// The arguments as the orchestrator passes them (with `--protocol` of
    /// this process's [`PROTOCOL_VERSION`], so that a stage of another version
    /// refuses at once).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--run-id".into(),
            format!("{:016x}", self.run_id),
            "--wait".into(),
            self.wait.to_string(),
        ];
        if let Some(c) = self.core {
            v.push("--core".into());
            v.push(c.to_string());
        }
        if !self.notify {
            v.push("--no-notify".into());
        }
        if let Some(p) = self.rt_priority {
            v.push("--rt-priority".into());
            v.push(p.to_string());
        }
        if self.mlock {
            v.push("--mlock".into());
        }
        // Only when it differs from the default: a stage that does not know
        // `--event` (the Python SDK) is only ever run with the socket event.
        if self.event != WakeEvent::Socket {
            v.push("--event".into());
            v.push(self.event.to_string());
        }
        v.push("--protocol".into());
        v.push(PROTOCOL_VERSION.to_string());
        v
    }
}

/// Why `StageArgs::parse_inner` refused.
enum ArgsOrProtocol {
    Args(String),
    Protocol(u32),
}

impl From<String> for ArgsOrProtocol {
    fn from(s: String) -> Self {
        ArgsOrProtocol::Args(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn args_round_trip() {
        let a = StageArgs {
            run_id: 0xabc,
            wait: WaitStrategy::Hybrid { spin_ns: 20_000 },
            core: Some(1),
            notify: false,
            rt_priority: Some(50),
            mlock: true,
            event: WakeEvent::Futex,
        };
        assert_eq!(StageArgs::parse(a.to_args()).expect("parse"), a);
        assert!(matches!(
            StageArgs::parse(vec!["--wait".into(), "block".into()]),
            Err(StageError::Args(_))
        ));
        assert!(matches!(
            StageArgs::parse(vec!["--bogus".into()]),
            Err(StageError::Args(_))
        ));
        let mut bad = a.to_args();
        let i = bad
            .iter()
            .position(|s| s == "--rt-priority")
            .expect("passed")
            + 1;
        bad[i] = "0".into();
        assert!(matches!(StageArgs::parse(bad), Err(StageError::Args(m)) if m.contains("1..=99")));
    }

    #[test]
    fn a_stages_own_arguments_are_kept_apart_in_order() {
        let a = StageArgs {
            run_id: 0xabc,
            wait: WaitStrategy::Yield,
            core: Some(1),
            notify: false,
            rt_priority: None,
            mlock: true,
            event: WakeEvent::Socket,
        };
        let mut argv: Vec<String> = ["--kp", "30", "-v", "gains.toml"].map(String::from).into();
        argv.extend(a.to_args());
        let (parsed, user) = StageArgs::parse_with_user(argv.clone()).expect("parse");
        assert_eq!(parsed, a);
        assert_eq!(user, ["--kp", "30", "-v", "gains.toml"]);
        // A stage without arguments of its own refuses the first one.
        let e = StageArgs::parse(argv).expect_err("refused");
        assert!(
            matches!(&e, StageError::Args(m) if m == "unknown argument `--kp`"),
            "{e:?}"
        );
        // A stage option's value is never the user's, whatever it looks like.
        let (ours, theirs) = split_args(["--core", "--kp", "x"].map(String::from));
        assert_eq!(
            (ours, theirs),
            (
                vec!["--core".to_string(), "--kp".into()],
                vec!["x".to_string()]
            )
        );
    }

    #[test]
    fn another_protocol_is_refused_with_its_exit_code() {
        let mut args = StageArgs {
            run_id: 1,
            wait: WaitStrategy::Block,
            core: None,
            notify: true,
            rt_priority: None,
            mlock: false,
            event: WakeEvent::Socket,
        }
        .to_args();
        assert!(!args.iter().any(|a| a == "--event"), "socket is not passed");
        let n = args.len();
        assert_eq!(
            args[n - 2..],
            ["--protocol".to_string(), PROTOCOL_VERSION.to_string()]
        );
        args[n - 1] = (PROTOCOL_VERSION + 1).to_string();
        let e = StageArgs::parse(args).expect_err("must refuse");
        assert!(
            matches!(e, StageError::Protocol { ours, theirs } if ours == PROTOCOL_VERSION && theirs == PROTOCOL_VERSION + 1),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains(&format!("v{PROTOCOL_VERSION}")), "{text}");
        assert!(
            text.contains(&format!("v{}", PROTOCOL_VERSION + 1)),
            "{text}"
        );
        assert_eq!(
            protocol_of_exit(i32::from(e.exit_code())),
            Some(PROTOCOL_VERSION)
        );
        assert_eq!(protocol_of_exit(1), None);
        assert_eq!(protocol_of_exit(101), None);
    }
}
