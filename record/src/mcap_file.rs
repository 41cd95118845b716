//! A small MCAP writer (<https://mcap.dev/spec>) for `flight.mcap`: what
//! the flight log needs and no more, built for a cost per message of a
//! copy into the open chunk.
//!
//! Layout: magic, header, every schema and channel record (declared before
//! the first message), then chunks of message records, each followed by
//! its message index records; data end (with the data section's CRC); the
//! summary (schemas, channels, statistics, chunk indexes) and its offsets;
//! footer (with the summary's CRC); magic. Each chunk holds about
//! `chunk_bytes` of records and is compressed whole, in one zstd call, when
//! it is full (no per-message stream calls); its records' CRC is written too.
//!
//! Why not the `mcap` crate's writer: it writes each record in several
//! small writes through a streaming zstd encoder (one stream call each,
//! about half of its time per message in the profile) and books each
//! message in maps. Both readers we test against (the `mcap` crate's and
//! the PyPI `mcap` package) read these files, CRCs checked.

use std::io::{self, Write};

/// The file's first and last 8 bytes.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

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

/// Writes an MCAP file to `out`, front to back (no seeking).
pub struct Writer<W: Write> {
    out: W,
    /// Bytes written so far.
    pos: u64,
    /// CRC of the data section so far.
    data_crc: crc32fast::Hasher,
    schemas: Vec<Schema>,
    channels: Vec<Channel>,
    /// The open chunk's records, and its first and last log time.
    chunk: Vec<u8>,
    chunk_time: Option<(u64, u64)>,
    chunk_bytes: usize,
    /// Per channel (by id): (log time, offset in the chunk) of the open chunk's messages.
    index: Vec<Vec<(u64, u64)>>,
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

impl<W: Write> Writer<W> {
    /// Start the file (magic and header) with chunks of about `chunk_bytes`
    /// compressed at zstd level `level` (negative: zstd's fast levels).
    pub fn new(out: W, library: &str, level: i32, chunk_bytes: usize) -> io::Result<Self> {
        let mut w = Writer {
            out,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk: Vec::with_capacity(chunk_bytes + (64 << 10)),
            chunk_time: None,
            chunk_bytes,
            index: Vec::new(),
            chunk_indexes: Vec::new(),
            counts: Vec::new(),
            messages: 0,
            time: None,
            zstd: zstd::bulk::Compressor::new(level)?,
            compressed: Vec::with_capacity(zstd::zstd_safe::compress_bound(
                chunk_bytes + (64 << 10),
            )),
            scratch: Vec::with_capacity(4096),
        };
        w.put_data(MAGIC)?;
        let mut b = std::mem::take(&mut w.scratch);
        b.clear();
        record(&mut b, op::HEADER, |b| {
            bytes32(b, b"");
            bytes32(b, library.as_bytes());
        });
        w.put_data(&b)?;
        w.scratch = b;
        Ok(w)
    }

    /// Write `bytes` in the data section.
    fn put_data(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn schema_record(b: &mut Vec<u8>, s: &Schema) {
        record(b, op::SCHEMA, |b| {
            u16le(b, s.id);
            bytes32(b, s.name.as_bytes());
            bytes32(b, s.encoding.as_bytes());
            bytes32(b, &s.data);
        });
    }

    fn channel_record(b: &mut Vec<u8>, c: &Channel) {
        record(b, op::CHANNEL, |b| {
            u16le(b, c.id);
            u16le(b, c.schema_id);
            bytes32(b, c.topic.as_bytes());
            bytes32(b, c.encoding.as_bytes());
            array32(b, |_| {}); // no metadata
        });
    }

    /// Declare a schema (before the first message); its id, from 1.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let s = Schema {
            id: self.schemas.len() as u16 + 1,
            name: name.into(),
            encoding: encoding.into(),
            data: data.into(),
        };
        let mut b = std::mem::take(&mut self.scratch);
        b.clear();
        Self::schema_record(&mut b, &s);
        let r = self.put_data(&b);
        self.scratch = b;
        let id = s.id;
        self.schemas.push(s);
        r.map(|()| id)
    }

    /// Declare a channel of `schema_id` (before the first message); its id, from 1.
    pub fn add_channel(&mut self, schema_id: u16, topic: &str, encoding: &str) -> io::Result<u16> {
        let c = Channel {
            id: self.channels.len() as u16 + 1,
            schema_id,
            topic: topic.into(),
            encoding: encoding.into(),
        };
        let mut b = std::mem::take(&mut self.scratch);
        b.clear();
        Self::channel_record(&mut b, &c);
        let r = self.put_data(&b);
        self.scratch = b;
        let id = c.id;
        self.channels.push(c);
        self.index.resize(self.channels.len() + 1, Vec::new());
        self.counts.resize(self.channels.len() + 1, 0);
        r.map(|()| id)
    }

    /// Write one message on `channel` (an id [`Writer::add_channel`] gave).
    pub fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_ns: u64,
        data: &[u8],
    ) -> io::Result<()> {
        let c = usize::from(channel);
        if c == 0 || c >= self.index.len() {
            return Err(io::Error::other(format!("no channel {channel}")));
        }
        let widen = |t: Option<(u64, u64)>| {
            Some(t.map_or((log_ns, log_ns), |(a, b)| (a.min(log_ns), b.max(log_ns))))
        };
        self.chunk_time = widen(self.chunk_time);
        self.time = widen(self.time);
        self.index[c].push((log_ns, self.chunk.len() as u64));
        let b = &mut self.chunk;
        b.push(op::MESSAGE);
        u64le(b, 2 + 4 + 8 + 8 + data.len() as u64);
        u16le(b, channel);
        u32le(b, sequence);
        u64le(b, log_ns);
        u64le(b, log_ns);
        b.extend_from_slice(data);
        self.counts[c] += 1;
        self.messages += 1;
        if self.chunk.len() >= self.chunk_bytes {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Compress and write the open chunk and its message indexes (nothing if empty).
    fn close_chunk(&mut self) -> io::Result<()> {
        let Some((start_ns, end_ns)) = self.chunk_time.take() else {
            return Ok(());
        };
        self.compressed.clear();
        self.zstd
            .compress_to_buffer(&self.chunk, &mut self.compressed)?;
        let mut b = std::mem::take(&mut self.scratch);
        b.clear();
        let (chunk, compressed) = (&self.chunk, &self.compressed);
        record(&mut b, op::CHUNK, |b| {
            u64le(b, start_ns);
            u64le(b, end_ns);
            u64le(b, chunk.len() as u64);
            u32le(b, crc32fast::hash(chunk));
            bytes32(b, b"zstd");
            u64le(b, compressed.len() as u64);
        });
        // The record's length counts the compressed bytes that follow.
        let len = (b.len() - 9 + compressed.len()) as u64;
        b[1..9].copy_from_slice(&len.to_le_bytes());
        let offset = self.pos;
        let length = (b.len() + compressed.len()) as u64;
        let r = self.put_data(&b).and_then(|()| {
            let c = std::mem::take(&mut self.compressed);
            let r = self.put_data(&c);
            self.compressed = c;
            r
        });
        // The message indexes, one record per channel with messages in the chunk.
        b.clear();
        let mut message_indexes = Vec::new();
        for (id, entries) in self
            .index
            .iter_mut()
            .enumerate()
            .filter(|(_, e)| !e.is_empty())
        {
            message_indexes.push((id as u16, offset + length + b.len() as u64));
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
        let r = r.and_then(|()| self.put_data(&b));
        self.chunk_indexes.push(ChunkIndex {
            start_ns,
            end_ns,
            offset,
            length,
            message_indexes,
            message_index_length: b.len() as u64,
            compressed: self.compressed.len() as u64,
            uncompressed: self.chunk.len() as u64,
        });
        self.scratch = b;
        self.chunk.clear();
        r
    }

    /// Close the last chunk, write the data end, the summary and the
    /// footer; hand back the output (flushed).
    pub fn finish(mut self) -> io::Result<W> {
        self.close_chunk()?;
        let mut b = Vec::new();
        let crc = self.data_crc.clone().finalize();
        record(&mut b, op::DATA_END, |b| u32le(b, crc));
        self.put_data(&b)?;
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
        self.schemas
            .iter()
            .for_each(|s| Self::schema_record(&mut b, s));
        group(&mut b, op::SCHEMA, from);
        let from = b.len();
        self.channels
            .iter()
            .for_each(|c| Self::channel_record(&mut b, c));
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
