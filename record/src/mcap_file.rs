//! A small MCAP writer (<https://mcap.dev/spec>) for `flight.mcap`: what
//! the flight log needs and no more, built for a cost per message of a
//! copy into the open chunk.
//!
//! Layout: magic, header, every schema and channel record (declared before
//! the first message), then chunks of message records, each followed by
//! its message index records; data end (with the data section's CRC); the
//! summary (schemas, channels, statistics, chunk indexes) and its offsets;
//! footer (with the summary's CRC); magic. Each chunk holds about
//! `chunk_bytes` of records and is compressed whole, in one zstd call, on
//! the writer's own thread while the next chunk fills; its records' CRC is
//! written too. The bytes do not depend on the thread: the same messages
//! give the same file.
//!
//! Why not the `mcap` crate's writer: it writes each record in several
//! small writes through a streaming zstd encoder (one stream call each,
//! about half of its time per message in the profile) and books each
//! message in maps, all on the caller's thread. Both readers we test
//! against (the `mcap` crate's and the PyPI `mcap` package) read these
//! files, CRCs checked.

use std::io::{self, Write};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender};
use std::thread::JoinHandle;

/// The file's first and last 8 bytes.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Bytes of a message record before its data.
const MESSAGE_HEADER: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// Record opcodes.
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const STATISTICS: u8 = 0x0B;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

fn u16le(b: &mut Vec<u8>, v: u16) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn u32le(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn u64le(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_le_bytes());
}
/// A string or byte array: its `u32` length, then its bytes.
fn bytes32(b: &mut Vec<u8>, s: &[u8]) {
    u32le(b, s.len() as u32);
    b.extend_from_slice(s);
}

/// Append a record: opcode, `u64` length, then what `content` writes.
fn record(b: &mut Vec<u8>, opcode: u8, content: impl FnOnce(&mut Vec<u8>)) {
    b.push(opcode);
    let len_at = b.len();
    u64le(b, 0);
    content(b);
    let len = (b.len() - len_at - 8) as u64;
    b[len_at..len_at + 8].copy_from_slice(&len.to_le_bytes());
}

/// A map or array of fixed-size entries: its `u32` byte length, then the entries.
fn array32(b: &mut Vec<u8>, content: impl FnOnce(&mut Vec<u8>)) {
    let len_at = b.len();
    u32le(b, 0);
    content(b);
    let len = (b.len() - len_at - 4) as u32;
    b[len_at..len_at + 4].copy_from_slice(&len.to_le_bytes());
}

struct Schema {
    id: u16,
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct Channel {
    id: u16,
    schema_id: u16,
    topic: String,
    encoding: String,
}

/// What the summary says of one finished chunk.
struct ChunkIndex {
    start_ns: u64,
    end_ns: u64,
    offset: u64,
    length: u64,
    /// Channel id and offset of its message index record.
    message_indexes: Vec<(u16, u64)>,
    message_index_length: u64,
    compressed: u64,
    uncompressed: u64,
}

/// One chunk's message records as they are appended, with their index.
struct Chunk {
    /// The records are its first `len` bytes; what follows is room already
    /// zeroed once (it is never shrunk, so a message is not zeroed first).
    records: Vec<u8>,
    len: usize,
    /// Per channel (by id): (log time, offset in `records`) of its messages.
    index: Vec<Vec<(u64, u64)>>,
    /// First and last log time.
    time: Option<(u64, u64)>,
}

impl Chunk {
    fn new(bytes: usize, channels: usize) -> Self {
        Chunk {
            records: Vec::with_capacity(bytes + (64 << 10)),
            len: 0,
            index: vec![Vec::new(); channels + 1],
            time: None,
        }
    }

    /// The message records.
    fn bytes(&self) -> &[u8] {
        &self.records[..self.len]
    }

    /// Append a message record whose data `fill` writes in place (into at
    /// least `max_len` bytes; it returns how many it wrote).
    fn push_with(
        &mut self,
        channel: u16,
        sequence: u32,
        log_ns: u64,
        max_len: usize,
        fill: impl FnOnce(&mut [u8]) -> usize,
    ) {
        let (a, b) = self.time.unwrap_or((log_ns, log_ns));
        self.time = Some((a.min(log_ns), b.max(log_ns)));
        let start = self.len;
        self.index[usize::from(channel)].push((log_ns, start as u64));
        let end = start + MESSAGE_HEADER + max_len;
        if self.records.len() < end {
            self.records.resize(end, 0);
        }
        let (h, data) = self.records[start..end].split_at_mut(MESSAGE_HEADER);
        let len = fill(data).min(max_len);
        // The record's header: opcode, length, channel, sequence, log and
        // publish time.
        h[0] = op::MESSAGE;
        h[1..9].copy_from_slice(&((MESSAGE_HEADER - 9 + len) as u64).to_le_bytes());
        h[9..11].copy_from_slice(&channel.to_le_bytes());
        h[11..15].copy_from_slice(&sequence.to_le_bytes());
        h[15..23].copy_from_slice(&log_ns.to_le_bytes());
        h[23..31].copy_from_slice(&log_ns.to_le_bytes());
        self.len = start + MESSAGE_HEADER + len;
    }
}

/// The file side: compresses finished chunks, writes them and keeps what
/// the summary says.
struct File<W: Write> {
    out: W,
    /// Bytes written so far.
    pos: u64,
    /// CRC of the data section so far.
    data_crc: crc32fast::Hasher,
    schemas: Vec<Schema>,
    channels: Vec<Channel>,
    chunk_indexes: Vec<ChunkIndex>,
    /// Messages per channel (by id), and all.
    counts: Vec<u64>,
    messages: u64,
    time: Option<(u64, u64)>,
    zstd: zstd::bulk::Compressor<'static>,
    /// Reused: a compressed chunk, and a record being built.
    compressed: Vec<u8>,
    scratch: Vec<u8>,
}

/// The compressing thread: finished chunks in, emptied chunks back.
struct Compressor<W: Write> {
    chunks: SyncSender<Chunk>,
    emptied: Receiver<Chunk>,
    thread: JoinHandle<io::Result<File<W>>>,
}

/// Writes an MCAP file to `out`, front to back (no seeking). Messages are
/// appended to the open chunk; a full chunk is handed to a compressing
/// thread (started at the first full chunk, so it inherits the caller's
/// priority and CPUs), which compresses and writes it while the next one
/// fills: the caller only copies messages.
pub struct Writer<W: Write + Send + 'static> {
    /// The file, while no thread has it.
    file: Option<File<W>>,
    compressor: Option<Compressor<W>>,
    chunk: Chunk,
    chunk_bytes: usize,
    /// The first error of the compressing thread, kept for [`Writer::finish`].
    error: Option<io::Error>,
}

impl<W: Write + Send + 'static> Writer<W> {
    /// Start the file (magic and header) with chunks of about `chunk_bytes`
    /// compressed at zstd level `level` (negative: zstd's fast levels).
    pub fn new(out: W, library: &str, level: i32, chunk_bytes: usize) -> io::Result<Self> {
        let mut f = File {
            out,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            counts: vec![0],
            messages: 0,
            time: None,
            zstd: zstd::bulk::Compressor::new(level)?,
            compressed: Vec::with_capacity(zstd::zstd_safe::compress_bound(
                chunk_bytes + (64 << 10),
            )),
            scratch: Vec::with_capacity(4096),
        };
        f.put_data(MAGIC)?;
        f.put_record(op::HEADER, |b| {
            bytes32(b, b"");
            bytes32(b, library.as_bytes());
        })?;
        Ok(Writer {
            file: Some(f),
            compressor: None,
            chunk: Chunk::new(chunk_bytes, 0),
            chunk_bytes,
            error: None,
        })
    }

    fn declaring(&mut self) -> io::Result<&mut File<W>> {
        self.file
            .as_mut()
            .ok_or_else(|| io::Error::other("schemas and channels come before the first message"))
    }

    /// Declare a schema (before the first message); its id, from 1.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let f = self.declaring()?;
        let s = Schema {
            id: f.schemas.len() as u16 + 1,
            name: name.into(),
            encoding: encoding.into(),
            data: data.into(),
        };
        f.put_record(op::SCHEMA, |b| schema_record(b, &s))?;
        f.schemas.push(s);
        Ok(f.schemas.len() as u16)
    }

    /// Declare a channel of `schema_id` (before the first message); its id, from 1.
    pub fn add_channel(&mut self, schema_id: u16, topic: &str, encoding: &str) -> io::Result<u16> {
        let f = self.declaring()?;
        let c = Channel {
            id: f.channels.len() as u16 + 1,
            schema_id,
            topic: topic.into(),
            encoding: encoding.into(),
        };
        f.put_record(op::CHANNEL, |b| channel_record(b, &c))?;
        f.channels.push(c);
        f.counts.push(0);
        self.chunk.index.push(Vec::new());
        Ok(self.chunk.index.len() as u16 - 1)
    }

    /// Write one message on `channel` (an id [`Writer::add_channel`] gave).
    pub fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_ns: u64,
        data: &[u8],
    ) -> io::Result<()> {
        self.write_with(channel, sequence, log_ns, data.len(), |out| {
            out[..data.len()].copy_from_slice(data);
            data.len()
        })
    }

    /// [`Writer::write`] of a message that `fill` encodes in place, into
    /// the open chunk: it is given at least `max_len` bytes and returns
    /// how many it wrote (no more than `max_len` are kept).
    pub fn write_with(
        &mut self,
        channel: u16,
        sequence: u32,
        log_ns: u64,
        max_len: usize,
        fill: impl FnOnce(&mut [u8]) -> usize,
    ) -> io::Result<()> {
        if channel == 0 || usize::from(channel) >= self.chunk.index.len() {
            return Err(io::Error::other(format!("no channel {channel}")));
        }
        self.chunk
            .push_with(channel, sequence, log_ns, max_len, fill);
        if self.chunk.len >= self.chunk_bytes {
            self.ship()?;
        }
        Ok(())
    }

    /// Narrow zstd's match search for the chunks still to come: a hash
    /// table of `2^hash_log` entries and matches of at least `min_match`
    /// bytes (zstd's `ZSTD_c_hashLog`, `ZSTD_c_minMatch`). Records of
    /// doubles have few long matches (headers, keys) among random
    /// mantissas, where a shorter search finds the same ones for less.
    pub fn narrow_search(&mut self, hash_log: u32, min_match: u32) -> io::Result<()> {
        use zstd::zstd_safe::CParameter;
        let Some(f) = &mut self.file else {
            return Err(io::Error::other("the chunks are being compressed already"));
        };
        f.zstd.set_parameter(CParameter::HashLog(hash_log))?;
        f.zstd.set_parameter(CParameter::MinMatch(min_match))
    }

    /// Hand the open chunk to the compressing thread (started if need be)
    /// and carry on with an emptied one.
    fn ship(&mut self) -> io::Result<()> {
        if let Some(e) = self.error.take() {
            let kept = io::Error::new(e.kind(), e.to_string());
            self.error = Some(e);
            return Err(kept);
        }
        if self.compressor.is_none() {
            let Some(file) = self.file.take() else {
                return Err(io::Error::other("the MCAP file is gone"));
            };
            let (chunks, todo) = sync_channel::<Chunk>(1);
            let (done, emptied) = channel();
            let thread = std::thread::Builder::new()
                .name("mcap-zstd".into())
                .spawn(move || compress(file, todo, done))?;
            self.compressor = Some(Compressor {
                chunks,
                emptied,
                thread,
            });
        }
        let Some(c) = &self.compressor else {
            return Ok(());
        };
        let next = c
            .emptied
            .try_recv()
            .unwrap_or_else(|_| Chunk::new(self.chunk_bytes, self.chunk.index.len() - 1));
        let full = std::mem::replace(&mut self.chunk, next);
        if c.chunks.send(full).is_err() {
            // The thread stopped on an error: join it to keep the error.
            if let Some(c) = self.compressor.take() {
                self.error = Some(
                    join(c.thread)
                        .err()
                        .unwrap_or_else(|| io::Error::other("the MCAP thread stopped")),
                );
            }
            return Err(io::Error::other("the MCAP thread stopped"));
        }
        Ok(())
    }

    /// Close the last chunk, write the data end, the summary and the
    /// footer; hand back the output (flushed).
    pub fn finish(mut self) -> io::Result<W> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let last = std::mem::replace(&mut self.chunk, Chunk::new(0, 0));
        let f = match self.compressor.take() {
            Some(c) => {
                let sent = c.chunks.send(last);
                drop(c.chunks);
                let f = join(c.thread)?;
                sent.map_err(|_| io::Error::other("the MCAP thread stopped"))?;
                f
            }
            None => {
                let mut f = self
                    .file
                    .take()
                    .ok_or_else(|| io::Error::other("finished twice"))?;
                let mut last = last;
                f.write_chunk(&mut last)?;
                f
            }
        };
        f.finish()
    }
}

fn join<W: Write>(t: JoinHandle<io::Result<File<W>>>) -> io::Result<File<W>> {
    t.join()
        .map_err(|_| io::Error::other("the MCAP thread panicked"))?
}

/// The compressing thread's loop: every chunk is written in order.
fn compress<W: Write>(
    mut f: File<W>,
    todo: Receiver<Chunk>,
    done: Sender<Chunk>,
) -> io::Result<File<W>> {
    crate::sink::lower_priority(None);
    for mut c in todo {
        f.write_chunk(&mut c)?;
        let _ = done.send(c);
    }
    Ok(f)
}

fn schema_record(b: &mut Vec<u8>, s: &Schema) {
    u16le(b, s.id);
    bytes32(b, s.name.as_bytes());
    bytes32(b, s.encoding.as_bytes());
    bytes32(b, &s.data);
}

fn channel_record(b: &mut Vec<u8>, c: &Channel) {
    u16le(b, c.id);
    u16le(b, c.schema_id);
    bytes32(b, c.topic.as_bytes());
    bytes32(b, c.encoding.as_bytes());
    array32(b, |_| {}); // no metadata
}

impl<W: Write> File<W> {
    /// Write `bytes` in the data section.
    fn put_data(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Write one record in the data section.
    fn put_record(&mut self, opcode: u8, content: impl FnOnce(&mut Vec<u8>)) -> io::Result<()> {
        let mut b = std::mem::take(&mut self.scratch);
        b.clear();
        record(&mut b, opcode, content);
        let r = self.put_data(&b);
        self.scratch = b;
        r
    }

    /// Compress and write chunk `c` and its message indexes (nothing if
    /// empty); `c` is left empty.
    fn write_chunk(&mut self, c: &mut Chunk) -> io::Result<()> {
        let Some((start_ns, end_ns)) = c.time.take() else {
            return Ok(());
        };
        self.compressed.clear();
        self.zstd
            .compress_to_buffer(c.bytes(), &mut self.compressed)?;
        let mut b = std::mem::take(&mut self.scratch);
        b.clear();
        let compressed = &self.compressed;
        record(&mut b, op::CHUNK, |b| {
            u64le(b, start_ns);
            u64le(b, end_ns);
            u64le(b, c.len as u64);
            u32le(b, crc32fast::hash(c.bytes()));
            bytes32(b, b"zstd");
            u64le(b, compressed.len() as u64);
        });
        // The record's length counts the compressed bytes that follow.
        let len = (b.len() - 9 + compressed.len()) as u64;
        b[1..9].copy_from_slice(&len.to_le_bytes());
        let offset = self.pos;
        let length = (b.len() + compressed.len()) as u64;
        // The message indexes, one record per channel with messages in the chunk.
        let mut message_indexes = Vec::new();
        let indexes_at = b.len();
        for (id, entries) in c
            .index
            .iter_mut()
            .enumerate()
            .filter(|(_, e)| !e.is_empty())
        {
            let at = offset + length + (b.len() - indexes_at) as u64;
            message_indexes.push((id as u16, at));
            self.counts[id] += entries.len() as u64;
            self.messages += entries.len() as u64;
            record(&mut b, op::MESSAGE_INDEX, |b| {
                u16le(b, id as u16);
                array32(b, |b| {
                    for (t, at) in entries.drain(..) {
                        u64le(b, t);
                        u64le(b, at);
                    }
                });
            });
        }
        let (a, z) = self.time.unwrap_or((start_ns, end_ns));
        self.time = Some((a.min(start_ns), z.max(end_ns)));
        self.chunk_indexes.push(ChunkIndex {
            start_ns,
            end_ns,
            offset,
            length,
            message_indexes,
            message_index_length: (b.len() - indexes_at) as u64,
            compressed: compressed.len() as u64,
            uncompressed: c.len as u64,
        });
        c.len = 0;
        let c = std::mem::take(&mut self.compressed);
        let r = (self.put_data(&b[..indexes_at]))
            .and_then(|()| self.put_data(&c))
            .and_then(|()| self.put_data(&b[indexes_at..]));
        self.compressed = c;
        self.scratch = b;
        r
    }

    /// Write the data end, the summary and the footer; the output, flushed.
    fn finish(mut self) -> io::Result<W> {
        let crc = self.data_crc.clone().finalize();
        self.put_record(op::DATA_END, |b| u32le(b, crc))?;
        let summary_start = self.pos;
        let s = self.summary(summary_start);
        self.out.write_all(&s)?;
        self.out.write_all(MAGIC)?;
        self.out.flush()?;
        Ok(self.out)
    }
    /// The summary section, its offsets and the footer, for a summary at `start`.
    fn summary(&self, start: u64) -> Vec<u8> {
        let mut b = Vec::new();
        let mut groups = Vec::new();
        let mut group = |b: &mut Vec<u8>, opcode: u8, from: usize| {
            if b.len() > from {
                groups.push((opcode, start + from as u64, (b.len() - from) as u64));
            }
        };
        let from = b.len();
        for s in &self.schemas {
            record(&mut b, op::SCHEMA, |b| schema_record(b, s));
        }
        group(&mut b, op::SCHEMA, from);
        let from = b.len();
        for c in &self.channels {
            record(&mut b, op::CHANNEL, |b| channel_record(b, c));
        }
        group(&mut b, op::CHANNEL, from);
        let from = b.len();
        self.statistics(&mut b);
        group(&mut b, op::STATISTICS, from);
        let from = b.len();
        for c in &self.chunk_indexes {
            record(&mut b, op::CHUNK_INDEX, |b| {
                u64le(b, c.start_ns);
                u64le(b, c.end_ns);
                u64le(b, c.offset);
                u64le(b, c.length);
                array32(b, |b| {
                    for (id, at) in &c.message_indexes {
                        u16le(b, *id);
                        u64le(b, *at);
                    }
                });
                u64le(b, c.message_index_length);
                bytes32(b, b"zstd");
                u64le(b, c.compressed);
                u64le(b, c.uncompressed);
            });
        }
        group(&mut b, op::CHUNK_INDEX, from);
        let offsets_start = start + b.len() as u64;
        for (opcode, at, len) in groups {
            record(&mut b, op::SUMMARY_OFFSET, |b| {
                b.push(opcode);
                u64le(b, at);
                u64le(b, len);
            });
        }
        b.push(op::FOOTER);
        u64le(&mut b, 8 + 8 + 4);
        u64le(&mut b, start);
        u64le(&mut b, offsets_start);
        let crc = crc32fast::hash(&b);
        u32le(&mut b, crc);
        b
    }

    fn statistics(&self, b: &mut Vec<u8>) {
        let (start_ns, end_ns) = self.time.unwrap_or((0, 0));
        record(b, op::STATISTICS, |b| {
            u64le(b, self.messages);
            u16le(b, self.schemas.len() as u16);
            u32le(b, self.channels.len() as u32);
            u32le(b, 0); // attachments
            u32le(b, 0); // metadata
            u32le(b, self.chunk_indexes.len() as u32);
            u64le(b, start_ns);
            u64le(b, end_ns);
            array32(b, |b| {
                for (id, n) in self.counts.iter().enumerate().filter(|(_, n)| **n > 0) {
                    u16le(b, id as u16);
                    u64le(b, *n);
                }
            });
        });
    }
}
