"""The wire mirrors: layouts as ctypes computes them, names, header helpers."""

from __future__ import annotations

import ctypes

import pytest

from quadpipe import wire

HEADER_BYTES = 72  # 2 x u32, 6 x u64/f64, 4 x u32 (Rust: wire.rs size test)
# Payload doubles after the header, counted from the Rust structs' fields.
PAYLOAD_F64 = {
    "TickMsg": 1 + 4,  # kind + reserved (2 x u32 = 8 bytes), arg[4]
    "MeasurementMsg": 12 + 3 + 3 + 3 + 3 + 6 + 1 + 4,
    "EstimateMsg": 6 * 3 + wire.ESTIMATOR_STATE_LEN,
    "CommandMsg": 4 + 6 + 3 + wire.CONTROLLER_STATE_LEN,
    "TelemetryMsg": 12 + 8 * 3 + 4 + 1 + 4 * 3,
}


@pytest.mark.parametrize("name", sorted(wire.TYPES))
def test_fields_tile_the_struct_without_gaps(name: str) -> None:
    cls = wire.TYPES[name]
    size, align, fields = wire.layout(cls)
    assert size == ctypes.sizeof(cls)
    assert align == ctypes.alignment(cls) == 8
    assert [f[0] for f in fields] == [f[0] for f in cls._fields_]
    end = 0
    for field, offset, fsize in fields:
        assert offset == end, f"{name}.{field}: padding before it"
        assert offset % min(fsize, 8) == 0, f"{name}.{field}: misaligned"
        end = offset + fsize
    assert end == size, f"{name}: padding at the end"


def test_header_is_72_bytes() -> None:
    assert ctypes.sizeof(wire.Header) == HEADER_BYTES
    assert wire.layout(wire.Header)[2][-1] == ("reserved", 68, 4)


@pytest.mark.parametrize("name", sorted(PAYLOAD_F64))
def test_message_sizes_match_the_rust_field_counts(name: str) -> None:
    cls = wire.TYPES[name]
    assert ctypes.sizeof(cls) == HEADER_BYTES + 8 * PAYLOAD_F64[name]
    assert wire.layout(cls)[2][0] == ("header", 0, HEADER_BYTES)


@pytest.mark.parametrize("name", sorted(wire.TYPES))
def test_type_names_are_versioned_rust_names(name: str) -> None:
    assert wire.TYPES[name].type_name() == f"quadpipe.v{wire.PROTOCOL_VERSION}.{name}"


def test_topics_are_distinct_and_name_the_services() -> None:
    topics = [c.TOPIC for c in wire.TYPES.values() if c is not wire.Header]
    assert len(set(topics)) == len(topics) == 5
    assert wire.service_name(0xAB, wire.CommandMsg.TOPIC) == "quadpipe/v1/00000000000000ab/command"
    assert wire.node_name(0xAB, "controller-py") == "quadpipe-v1-00000000000000ab-controller-py"


def test_set_error_keeps_the_low_flags_and_names_the_origin() -> None:
    h = wire.Header()
    h.flags = wire.FLAG_STOP | (0x7F << 8)
    h.set_error(wire.CONTROLLER, wire.ERROR_INTERNAL)
    assert h.flags & wire.FLAG_STOP
    assert h.flags & wire.FLAG_ERROR
    assert h.error_code() == wire.ERROR_INTERNAL
    assert h.origin == wire.CONTROLLER
