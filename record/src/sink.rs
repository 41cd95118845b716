//! [`FlightRecord`]: where `sim` and `launch` put each tick's row. The tick
//! thread only hands the row, as plain data, to the **recorder thread**
//! through a bounded lock-free single-producer queue (`handoff`,
//! [`QUEUE_LEN`] entries); the recorder formats `trajectory.csv` (1 MiB
//! buffer), serves the live view (`live`, with the `live` feature), keeps the incremental
//! metrics ([`quad_flight::metrics::Accumulator`]) and the bounded plot
//! series ([`Decimated`]), and hands each row on, through a second such
//! queue, to the **log thread**, which encodes `flight.mcap`
//! ([`super::mcap`]; its chunks are compressed on a third thread). Nothing
//! grows with the flight: the queues are fixed, the files are streamed.
//!
//! Why the log has a thread of its own: the CSV's formatting and the log's
//! encoding and compression are each about as much work as the flight's
//! step, so on one thread with the log the recorder would be the slowest
//! stage; apart, the work spreads over both cores (docs/performance.md, *Scheduling the record*).
//!
//! Lossless: when the queue is full the tick thread waits for room (a short
//! spin, then it parks until the recorder has freed `REFILL` entries and
//! wakes it) and counts the push as a *record wait*
//! ([`FlightRecord::record_waits`], `record_waits` in `latency.json`); a row
//! is never dropped. The recorder waits for the log thread the same way. A
//! consumer sleeps 1 ms when its queue is empty, so the tick thread makes no
//! system call for the record while there is room (but for the wake-up at
//! [`FlightRecord::finish`], which does not wait out the sleep).
//!
//! Where the recorder runs: started by [`FlightRecord::start`] (`launch`:
//! pinned to the core the placement leaves idle, before the orchestrator
//! pins itself, `SCHED_OTHER` at nice [`RECORDER_NICE`], below the tick
//! thread) or at the first row (`sim`, `compare`: no real-time tick to
//! protect, so at the caller's priority, where the scheduler shares both
//! cores fairly; at nice 10 the recorder would lose its core to each
//! wake-up of the tick thread). The log thread and the compressing thread are started
//! by the recorder, so they inherit its priority and CPU mask.
//!
//! The same record, the same bytes: `sim` and `launch` push the same rows
//! through the same code, so equal rows give byte-identical files.

use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Duration;

use super::csv::{format_row, header};
use super::handoff::{self, Receiver, Sender};
#[cfg(feature = "live")]
use super::live::LiveView;
use super::mcap::{McapLog, Streams};
use super::Decimated;
use quad_flight::config::FlightConfig;
use quad_flight::metrics::{Accumulator, Metrics};
use quad_flight::Row;
use quad_flight::RowSink;
use quad_latency::TickLatencies;

/// Entries the queue holds (a row and, in `launch`, its latencies per tick:
/// about 2000 ticks, 1.2 MB).
pub const QUEUE_LEN: usize = 4096;
/// Free entries a tick thread that found the queue full waits for (after
/// a short spin), so that it wakes once per refill rather than once per row
/// (about a millisecond of the recorder's work).
const REFILL: usize = QUEUE_LEN / 16;
/// Entries a consumer takes at a time, where they lie in its queue (no
/// copy out), before it frees their slots: a fraction of [`REFILL`], so a
/// waiting producer is woken about as soon as with one entry at a time.
const BATCH: usize = 64;
/// How long the recorder sleeps when its queue is empty.
const IDLE: Duration = Duration::from_millis(1);
/// How long the log thread sleeps when its queue is empty: longer, since
/// its queue holds seconds of rows at 1 kHz, so that in real time it wakes
/// a fifth as often.
const LOG_IDLE: Duration = Duration::from_millis(5);
/// The recorder thread's nice value (the tick thread's is 0, or it is real-time).
pub const RECORDER_NICE: i32 = 10;
/// Points of the reference path drawn on `/trajectory` at most.
const PATH_POINTS: usize = 4000;

/// What a finished record gives back.
#[derive(Debug, Clone)]
pub struct Finished {
    /// Rows recorded.
    pub ticks: u64,
    /// The flight's metrics (`metrics.json`).
    pub metrics: Metrics,
    /// A bounded, evenly decimated copy of the rows for the figures.
    pub plot_rows: Vec<Row>,
}

/// What the tick thread hands over: plain data, no allocation (boxing the
/// row, as clippy suggests for the size difference, would allocate per tick).
#[derive(Clone, Copy)]
#[allow(clippy::large_enum_variant)]
enum Entry {
    Row(Row),
    Latencies(u64, TickLatencies),
}

/// The record before its thread runs, and the thread once it does.
enum State {
    Ready(Box<Core>),
    Running {
        queue: Sender<Entry>,
        thread: JoinHandle<io::Result<Finished>>,
    },
    Done,
}

/// The streaming flight record of one run (the tick thread's handle).
pub struct FlightRecord {
    state: State,
    len: u64,
    waits: u64,
    /// Whether a log or a live view has a `/timing` channel (the tick's
    /// latencies are not handed over otherwise).
    timing: bool,
}

/// File, log, metrics and plot rows: where the rows end up (the recorder thread's side).
struct Core {
    /// `trajectory.csv` and the path it was opened at; `None`: rows are not written.
    file: Option<(io::BufWriter<std::fs::File>, PathBuf)>,
    line: String,
    metrics: Accumulator,
    plot: Decimated,
    /// `flight.mcap`, when asked for: here until the recorder starts, then
    /// on the log thread.
    mcap: Option<McapLog>,
    /// The log thread, or why it could not start (reported at the end).
    log: Option<io::Result<LogThread>>,
    /// The live view, when asked for.
    #[cfg(feature = "live")]
    live: Option<LiveView>,
    /// Control period [s] (the time of a tick's latencies).
    dt_s: f64,
    ticks: u64,
    /// The first write error; later rows are not written, [`FlightRecord::finish`] reports it.
    error: Option<io::Error>,
}

impl Core {
    fn push(&mut self, e: &Entry) {
        // `flight.mcap`: on the log thread, or here if it is not running.
        match (&mut self.log, &mut self.mcap) {
            (Some(Ok(t)), _) => t.send(*e),
            (_, Some(m)) => log_entry(m, e, self.dt_s),
            _ => {}
        }
        match e {
            Entry::Row(r) => self.push_row(r),
            #[cfg(feature = "live")]
            Entry::Latencies(tick, l) => {
                if let Some(v) = &mut self.live {
                    v.push_latencies(*tick, quad_common::tick_time(*tick, self.dt_s), l);
                }
            }
            #[cfg(not(feature = "live"))]
            Entry::Latencies(..) => {}
        }
    }

    fn push_row(&mut self, r: &Row) {
        if let (Some((w, _)), None) = (&mut self.file, &self.error) {
            self.line.clear();
            format_row(r, &mut self.line);
            if let Err(e) = w.write_all(self.line.as_bytes()) {
                self.error = Some(e);
            }
        }
        #[cfg(feature = "live")]
        if let Some(v) = &mut self.live {
            v.push(r);
        }
        self.metrics.push(r);
        self.plot.push(r);
        self.ticks += 1;
    }

    /// Flush the files and compute the metrics.
    fn finish(mut self) -> io::Result<Finished> {
        let mcap = match (self.log.take(), &mut self.mcap) {
            (Some(Ok(t)), _) => t.finish(),
            (Some(Err(e)), _) => Err(io::Error::new(
                e.kind(),
                format!("cannot start the thread of flight.mcap: {e}"),
            )),
            (None, Some(m)) => m.finish(),
            (None, None) => Ok(()),
        };
        #[cfg(feature = "live")]
        if let Some(v) = &mut self.live {
            v.finish();
        }
        if let Some((w, path)) = &mut self.file {
            if self.error.is_none() {
                if let Err(e) = w.flush() {
                    self.error = Some(e);
                }
            }
            if let Some(e) = self.error.take() {
                return Err(io::Error::new(
                    e.kind(),
                    format!("writing {}: {e}", path.display()),
                ));
            }
        }
        mcap?;
        Ok(Finished {
            ticks: self.ticks,
            metrics: self.metrics.finish(),
            plot_rows: self.plot.into_rows(),
        })
    }
}

/// `flight.mcap` on a thread of its own, fed by the recorder.
struct LogThread {
    queue: Sender<Entry>,
    thread: JoinHandle<io::Result<()>>,
}

impl LogThread {
    /// Start the log thread on `log` (from the recorder thread: it inherits
    /// the recorder's priority and CPUs).
    fn start(log: McapLog, dt_s: f64) -> io::Result<Self> {
        let (queue, rx) = handoff::channel(QUEUE_LEN, REFILL, REFILL);
        let thread = std::thread::Builder::new()
            .name("mcap-log".into())
            .spawn(move || write_log(log, rx, dt_s))?;
        Ok(LogThread { queue, thread })
    }

    /// Hand `e` on, waiting for room (the log thread stopping on an error
    /// ends the waiting; [`LogThread::finish`] reports the error).
    fn send(&mut self, e: Entry) {
        let thread = &self.thread;
        let _ = self.queue.push(e, || thread.is_finished());
    }

    /// Let the log thread write what is queued and finish the file.
    fn finish(self) -> io::Result<()> {
        let LogThread { queue, thread } = self;
        drop(queue);
        thread.thread().unpark();
        thread
            .join()
            .map_err(|_| io::Error::other("the log thread panicked"))?
    }
}

/// Write `e` into `log` (a tick's latencies at the tick's time, control period `dt_s` [s]).
fn log_entry(log: &mut McapLog, e: &Entry, dt_s: f64) {
    match e {
        Entry::Row(r) => log.push(r),
        Entry::Latencies(tick, l) => {
            log.push_latencies(*tick, quad_common::tick_time(*tick, dt_s), l)
        }
    }
}

/// The log thread: write every entry into `log` until the recorder's
/// handle is gone, then finish the file.
fn write_log(mut log: McapLog, mut queue: Receiver<Entry>, dt_s: f64) -> io::Result<()> {
    loop {
        match queue.drain_with(BATCH, |e| log_entry(&mut log, e, dt_s)) {
            0 if queue.is_done() => return log.finish(),
            // Woken early by the recorder, and at once by [`LogThread::finish`].
            0 => queue.idle(LOG_IDLE),
            _ => {}
        }
    }
}

/// The recorder thread: drain the queue until the tick thread's handle is
/// gone, then finish the files. `place`: `Some(core)` lowers its priority
/// (and pins it to `core` if given), `None` keeps the caller's.
fn record(
    mut core: Box<Core>,
    mut queue: Receiver<Entry>,
    place: Option<Option<usize>>,
) -> io::Result<Finished> {
    if let Some(core_id) = place {
        lower_priority(core_id);
    }
    if let Some(log) = core.mcap.take() {
        core.log = Some(LogThread::start(log, core.dt_s));
    }
    loop {
        match queue.drain_with(BATCH, |e| core.push(e)) {
            0 if queue.is_done() => break,
            // Woken at once by [`FlightRecord::finish`].
            0 => queue.idle(IDLE),
            _ => {}
        }
    }
    core.finish()
}

/// Make the calling thread `SCHED_OTHER` at [`RECORDER_NICE`], on `core`
/// if given. Refusals are ignored: the record is correct anywhere, only slower.
pub(crate) fn lower_priority(core: Option<usize>) {
    // SAFETY: plain system calls on the calling thread with valid arguments;
    // the cpu_set_t is zeroed and `c` is checked against its size.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        libc::setpriority(
            libc::PRIO_PROCESS,
            libc::gettid() as libc::id_t,
            RECORDER_NICE,
        );
        if let Some(c) = core.filter(|c| *c < libc::CPU_SETSIZE as usize) {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(c, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        }
    }
}

/// The reference path of `cfg` as points \[m\], at most `PATH_POINTS`,
/// evenly spaced in time over the flight (both ends included).
pub fn reference_path(cfg: &FlightConfig) -> Vec<[f64; 3]> {
    let duration_s = cfg.ticks() as f64 * cfg.dt_s;
    let n = ((duration_s * 20.0).ceil() as usize).clamp(1, PATH_POINTS - 1);
    (0..=n)
        .map(|i| cfg.reference.eval(duration_s * i as f64 / n as f64).pos)
        .collect()
}

impl FlightRecord {
    /// Create `path` (`trajectory.csv`) and write its header.
    pub fn create(path: &Path, dt_s: f64) -> io::Result<Self> {
        let f = std::fs::File::create(path)?;
        let mut w = io::BufWriter::with_capacity(1 << 20, f);
        writeln!(w, "{}", header().join(","))?;
        let mut r = Self::without_file(dt_s);
        if let State::Ready(core) = &mut r.state {
            core.file = Some((w, path.to_path_buf()));
        }
        Ok(r)
    }

    /// A record that keeps the metrics and the plot rows but writes no file
    /// (the bench's runs).
    pub fn without_file(dt_s: f64) -> Self {
        FlightRecord {
            state: State::Ready(Box::new(Core {
                file: None,
                line: String::with_capacity(1024),
                metrics: Accumulator::new(dt_s),
                plot: Decimated::new(),
                mcap: None,
                log: None,
                #[cfg(feature = "live")]
                live: None,
                dt_s,
                ticks: 0,
                error: None,
            })),
            len: 0,
            waits: 0,
            timing: false,
        }
    }

    /// Also write `path` (`flight.mcap`) with `streams` while the flight
    /// runs, with `cfg`'s reference path on `/trajectory`. The error does not
    /// repeat the path (the caller names it). Before [`FlightRecord::start`] only.
    pub fn with_mcap(
        mut self,
        path: &Path,
        streams: Streams,
        cfg: &FlightConfig,
    ) -> io::Result<Self> {
        if let State::Ready(core) = &mut self.state {
            core.mcap = Some(McapLog::create(
                path,
                streams,
                &reference_path(cfg),
                cfg.dt_s,
            )?);
            self.timing |= streams == Streams::FlightAndTiming;
        }
        Ok(self)
    }

    /// Also serve the flight on `view` while it runs. Before
    /// [`FlightRecord::start`] only.
    #[cfg(feature = "live")]
    pub fn with_live(mut self, view: LiveView) -> Self {
        if let State::Ready(core) = &mut self.state {
            self.timing |= view.has_timing();
            core.live = Some(view);
        }
        self
    }

    /// Start the recorder thread below the calling (tick) thread, at nice
    /// [`RECORDER_NICE`], pinned to `core` if given (nothing if it runs
    /// already): `launch`. The thread inherits the caller's CPU mask
    /// otherwise, so start it before the caller pins itself.
    pub fn start(&mut self, core: Option<usize>) -> io::Result<()> {
        self.spawn(Some(core))
    }

    /// Start the recorder thread; `place` as [`record`]'s (`None`: the
    /// first row of `sim` starts it at the caller's priority and CPUs).
    fn spawn(&mut self, place: Option<Option<usize>>) -> io::Result<()> {
        let State::Ready(_) = self.state else {
            return Ok(());
        };
        let State::Ready(rec) = std::mem::replace(&mut self.state, State::Done) else {
            return Ok(());
        };
        // No early wake-up of the recorder: the tick thread makes no system
        // call for the record while there is room.
        let (queue, rx) = handoff::channel(QUEUE_LEN, REFILL, QUEUE_LEN);
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || record(rec, rx, place))?;
        self.state = State::Running { queue, thread };
        Ok(())
    }

    /// Hand `e` to the recorder, waiting for room if the queue is full.
    fn send(&mut self, e: Entry) {
        if let State::Ready(_) = self.state {
            if let Err(err) = self.spawn(None) {
                // No thread: the state is gone, the error shows at finish.
                eprintln!("orchestrator: cannot start the recorder thread: {err}");
                return;
            }
        }
        let State::Running { queue, thread } = &mut self.state else {
            return;
        };
        // A recorder that died drops the row; finish reports it.
        if let Ok(waited) = queue.push(e, || thread.is_finished()) {
            self.waits += u64::from(waited);
        }
    }

    /// Record tick `tick`'s hop and compute times (`launch`: into
    /// `flight.mcap`'s timing channel; nothing without one).
    pub fn push_latencies(&mut self, tick: u64, l: TickLatencies) {
        if self.timing {
            self.send(Entry::Latencies(tick, l));
        }
    }

    /// Rows recorded so far.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether no row was recorded yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Pushes that found the queue full and waited for the recorder.
    pub fn record_waits(&self) -> u64 {
        self.waits
    }

    /// Let the recorder drain the queue, flush the files and compute the
    /// metrics. Rows pushed after this are ignored; a second call is an error.
    pub fn finish(&mut self) -> io::Result<Finished> {
        match std::mem::replace(&mut self.state, State::Done) {
            State::Ready(core) => core.finish(),
            State::Running { queue, thread } => {
                drop(queue);
                thread.thread().unpark();
                thread
                    .join()
                    .map_err(|_| io::Error::other("the recorder thread panicked"))?
            }
            State::Done => Err(io::Error::other("the flight record was already finished")),
        }
    }
}

impl RowSink for FlightRecord {
    /// Hand the row to the recorder (file, log, metrics, plot series). A
    /// write error is kept for [`FlightRecord::finish`] (the flight itself goes on).
    fn push(&mut self, r: &Row) {
        if let State::Done = self.state {
            return;
        }
        self.send(Entry::Row(*r));
        self.len += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_flight::config::{self, parse_set, Overrides, Scenario};

    #[test]
    fn a_record_streams_the_rows_to_a_file_that_reads_back_to_the_same_metrics() {
        let o = Overrides {
            scenario: Some(Scenario::C),
            config_file: None,
            sets: vec![parse_set("duration_s=3").expect("set")],
        };
        let cfg = config::load(&o).expect("config");
        let (rows, err) = quad_flight::run(&cfg);
        assert!(err.is_none());
        let dir = std::env::temp_dir().join(format!("record-sink-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("trajectory.csv");
        let mut rec = FlightRecord::create(&path, cfg.dt_s).expect("create");
        for r in &rows {
            rec.push(r);
        }
        let fin = rec.finish().expect("finish");
        assert_eq!(fin.ticks, rows.len() as u64);
        assert_eq!(
            fin.plot_rows.len(),
            rows.len(),
            "3000 rows are under the plot capacity"
        );
        let back: Vec<Row> = crate::read_rows(&path)
            .expect("open")
            .collect::<io::Result<_>>()
            .expect("rows");
        assert_eq!(back.len(), rows.len());
        let m = quad_flight::metrics::compute(&back, cfg.dt_s);
        assert_eq!(
            serde_json::to_string(&m).expect("json"),
            serde_json::to_string(&fin.metrics).expect("json")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
