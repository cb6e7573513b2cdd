"""The OPC UA information model and credential handling, without a server (and mostly
without asyncua: these parts must work when the optional extra is missing)."""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pytest

from interfaces import create_interface
from interfaces.conformance import smooth_segment
from interfaces.opcua import model as m
from interfaces.opcua.security import (
    Credentials,
    client_credentials,
    read_password_file,
    server_credentials,
)
from sbc.kernel.contracts import SampledSegment
from sbc.kernel.errors import ConfigError


@pytest.fixture(autouse=True)
def _no_credentials_in_env(monkeypatch):
    monkeypatch.delenv("SBC_OPCUA_PASSWORD", raising=False)
    monkeypatch.delenv("SBC_OPCUA_USER", raising=False)


# -- endpoints -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("opc.tcp://127.0.0.1:4841", ("127.0.0.1", 4841)),
        ("opc.tcp://localhost", ("localhost", 4840)),
        ("opc.tcp://cell-7.example:48010/robot", ("cell-7.example", 48010)),
        ("opc.tcp://[::1]:4840", ("::1", 4840)),
    ],
)
def test_endpoints_parse(url, expected):
    assert m.parse_endpoint(url) == expected
    host, port = expected
    assert m.parse_endpoint(m.format_endpoint(host, port)) == expected


@pytest.mark.parametrize(
    ("url", "needle"),
    [
        ("http://127.0.0.1:4840", "opc.tcp://"),
        ("opc.tcp://:4840", "no host"),
        ("opc.tcp://127.0.0.1:99999", "bad port"),
        ("", "opc.tcp://"),
    ],
)
def test_bad_endpoints_are_config_errors(url, needle):
    with pytest.raises(ConfigError, match=needle):
        m.parse_endpoint(url)


def test_credentials_in_the_url_are_refused_without_echoing_them():
    with pytest.raises(ConfigError, match="credentials in the URL") as info:
        m.parse_endpoint("opc.tcp://sbc:hunter2@127.0.0.1:4840")
    assert "hunter2" not in str(info.value)


# -- trajectories on the wire ----------------------------------------------------------
def test_segments_round_trip_exactly(panda):
    names = panda.joint_names
    q0 = np.asarray(panda.home_rad)
    seg = smooth_segment(names, q0, q0 + 0.1, duration_s=1.0, rate_hz=50.0)
    back = m.decode_segment(*m.encode_segment(m.wire_segment(seg, 100.0)))
    assert back.joint_names == tuple(names)
    np.testing.assert_array_equal(back.times_s, seg.times_s)  # sparse enough: sent as is
    np.testing.assert_array_equal(back.positions_rad, seg.positions_rad)
    np.testing.assert_array_equal(back.velocities_rad_s, seg.velocities_rad_s)


def test_dense_segments_are_resampled_keeping_the_end_points(panda):
    names = panda.joint_names
    q0 = np.asarray(panda.home_rad)
    seg = smooth_segment(names, q0, q0 - 0.2, duration_s=0.73, rate_hz=1000.0)
    wire = m.wire_segment(seg, 100.0)
    assert isinstance(wire, SampledSegment) and 73 <= len(wire.times_s) <= 75  # ~100 Hz
    assert wire.duration_s == seg.duration_s
    np.testing.assert_array_equal(wire.sample(0.0)[0], seg.sample(0.0)[0])
    np.testing.assert_array_equal(wire.sample(0.73)[0], seg.sample(0.73)[0])


def test_the_servers_segment_samples_exactly_like_sampled_segment():
    rng = np.random.default_rng(3)
    names = [f"j{i}" for i in range(7)]
    seg = smooth_segment(names, rng.normal(size=7), rng.normal(size=7), 1.37, rate_hz=100.0)
    wire = m.decode_segment(*m.encode_segment(seg))
    assert isinstance(wire, SampledSegment)
    for t in [*rng.uniform(-0.2, 1.6, 500), *seg.times_s, 1.37, 0.0]:
        for a, b in zip(seg.sample(float(t)), wire.sample(float(t)), strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (([], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]), "JointNames"),
        ((["a"], [0.0], [0.0], [0.0]), "at least 2"),
        ((["a", "b"], [0.0, 1.0], [0.0, 0.0, 0.0], [0.0] * 4), "2 samples x 2 joints"),
        ((["a"], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), "increase strictly"),
        ((["a"], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0]), "start at 0"),
        ((["a"], [0.0, 1.0], [0.0, float("nan")], [0.0, 0.0]), "finite"),
    ],
)
def test_malformed_trajectories_are_rejected(args, needle):
    with pytest.raises(ValueError, match=needle):
        m.decode_segment(*args)


def test_trajectory_timeout_scales_with_duration():
    assert m.trajectory_timeout_s(5.0, 0.0) == 5.0
    assert m.trajectory_timeout_s(5.0, 3.0) == 11.0


def test_unece_unit_ids():
    # OPC 10000-8: UnitId of "C81" (radian) and "2A" (radian per second).
    assert m.unece_unit_id("C81") == 4405297
    assert m.unece_unit_id("2A") == 12865


# -- credentials -----------------------------------------------------------------------
def test_client_credentials_precedence(monkeypatch, tmp_path):
    assert client_credentials(None, None, None) is None  # anonymous
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", "from-env")
    assert client_credentials(None, None, None) == Credentials("sbc", "from-env")
    monkeypatch.setenv("SBC_OPCUA_USER", "operator")
    assert client_credentials(None, None, None).user == "operator"
    assert client_credentials("alice", None, None).user == "alice"
    f = tmp_path / "pw"
    f.write_text("from-file\nignored second line\n")
    f.chmod(0o600)
    assert client_credentials(None, None, str(f)).password == "from-file"
    assert client_credentials(None, "api", str(f)).password == "api"


def test_a_user_without_password_is_a_config_error():
    with pytest.raises(ConfigError, match="no password for OPC UA user 'alice'"):
        client_credentials("alice", None, None)


def test_password_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        read_password_file(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.write_text("\n")
    with pytest.raises(ConfigError, match="empty"):
        read_password_file(empty)
    # unbounded or blocking reads are refused before anything is read
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for path in ("/dev/zero", fifo):
        with pytest.raises(ConfigError, match="not a regular file"):
            read_password_file(path)
    big = tmp_path / "big"
    big.write_text("x" * 10_000)
    with pytest.raises(ConfigError, match="4,096 bytes"):
        read_password_file(big)


def test_server_generates_a_password_when_none_is_given(monkeypatch):
    a, b = server_credentials(None, None), server_credentials(None, None)
    assert a.generated and a.user == "sbc" and len(a.password) >= 16
    assert a.password != b.password
    monkeypatch.setenv("SBC_OPCUA_PASSWORD", "chosen")
    c = server_credentials("op", None)
    assert c == Credentials("op", "chosen") and not c.generated


def test_passwords_never_show_in_repr():
    assert "s3cret" not in repr(Credentials("sbc", "s3cret"))


# -- the optional extra ----------------------------------------------------------------
def test_missing_asyncua_is_a_config_error_naming_the_extra(monkeypatch, product, cell, panda):
    monkeypatch.setitem(sys.modules, "asyncua", None)  # import asyncua -> ImportError
    with pytest.raises(ConfigError, match=r"sbc\[opcua\]"):
        m.require_asyncua()
    # The backend constructs without asyncua; connecting names the extra.
    iface = create_interface("opcua", product=product, cell=cell, robot=panda)
    with pytest.raises(ConfigError, match=r"sbc\[opcua\]"):
        iface.connect()
    iface.close()


def test_client_options_are_checked_at_construction(product, cell, panda):
    def make(**options):
        return create_interface("opcua", product=product, cell=cell, robot=panda, **options)

    with pytest.raises(ConfigError, match="--call-timeout"):
        make(timeout_s=0)
    with pytest.raises(ConfigError, match="--security"):
        make(security="tls")
    with pytest.raises(ConfigError, match="--endpoint"):
        make(endpoint="tcp://x")
    with pytest.raises(ConfigError, match="bad options"):
        make(warp=True)


def test_run_takes_opcua_flags_only_for_the_opcua_interface():
    from sbc.cli.run import _opcua_options

    ns = argparse.Namespace(
        interface="kinematic",
        endpoint="opc.tcp://127.0.0.1:4840",
        user=None,
        password_file=None,
        call_timeout=None,
        security=None,
    )
    with pytest.raises(ConfigError, match="--endpoint: only for --interface opcua"):
        _opcua_options(ns)
    ns.interface = "opcua"
    ns.call_timeout = 2.5
    assert _opcua_options(ns) == {"endpoint": "opc.tcp://127.0.0.1:4840", "timeout_s": 2.5}


# -- the node table --------------------------------------------------------------------
def test_the_node_table_lists_parents_before_children():
    seen: set[tuple[str, ...]] = set()
    keys = [key for key, _, _ in m.address_space("panda", ["j1", "j2"])]
    assert len(keys) == len(set(keys))  # every concrete key names one node
    for _, _row, path in m.address_space("panda", ["j1", "j2"]):
        assert len(path) == 1 or path[:-1] in seen, path
        seen.add(path)
    assert ("MotionDeviceSystem", "MotionDevices", "panda", "Axes", "j2", "ParameterSet",
            "ActualSpeed") in seen  # fmt: skip
    for row in m.NODES:
        if row.kind == m.METHOD:
            assert m.parent_of(row) is not None and m.parent_of(row).kind == m.OBJECT
            assert row.commands == (row.key != "abort")  # only Abort needs no lease


def test_the_docs_describe_every_node_of_the_table():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "opcua.md").read_text()
    for row in m.NODES:
        if m.ROBOT not in row.path[-1:] and m.JOINT not in row.path[-1:]:
            assert row.name in text, row.name
    for row in m.NODES:
        for arg in row.args:
            assert f"{arg.name}: {arg.vtype}" in text, (row.name, arg.name)


# -- method arguments ------------------------------------------------------------------
class _Variant:
    """What asyncua hands a method callback (duck-typed, no asyncua needed)."""

    def __init__(self, value, vtype, is_array=None, dims=None):
        self.Value = value
        self.VariantType = type("VT", (), {"name": vtype})()
        self.is_array = isinstance(value, list) if is_array is None else is_array
        self.Dimensions = dims


@pytest.mark.parametrize(
    ("key", "args", "expected"),
    [
        ("close", [_Variant(3, "Int32")], [3]),
        ("close", [_Variant(3, "Int64")], [3]),  # generic tools send Int64
        ("reset", [_Variant(2**63 - 1, "Int64")], [2**63 - 1]),
        ("open", [], []),
        ("trajectory", [_Variant(["a"], "String"), _Variant([0, 1.0], "Double"),
                        _Variant([0.0, 1.0], "Float"), _Variant(None, "Double", True)],
         [["a"], [0.0, 1.0], [0.0, 1.0], [], None]),
        ("trajectory", [_Variant(["a"], "String"), _Variant([0, 1.0], "Double"),
                        _Variant([0.0, 1.0], "Double"), _Variant([0.0, 0.0], "Double"),
                        _Variant(True, "Boolean")],
         [["a"], [0.0, 1.0], [0.0, 1.0], [0.0, 0.0], True]),
    ],
)  # fmt: skip
def test_well_formed_arguments_become_python_values(key, args, expected):
    assert m.parse_arguments(m.node(key), args) == expected


@pytest.mark.parametrize(
    ("key", "args", "index", "code", "needle"),
    [
        ("close", [_Variant("abc", "String")], 0, "BadTypeMismatch", "Part: expected Int32, got String 'abc'"),
        ("close", [_Variant(1.5, "Double")], 0, "BadTypeMismatch", "got Double 1.5"),
        ("close", [_Variant(True, "Boolean")], 0, "BadTypeMismatch", "got Boolean True"),
        ("close", [], None, "BadArgumentsMissing", r"expected 1 argument \(Part: Int32\), got 0"),
        ("open", [_Variant(1, "Int32")], None, "BadTooManyArguments", r"expected 0 arguments"),
        ("trajectory", [_Variant(["a"], "String"), _Variant(["0"], "String"),
                        _Variant([], "Double"), _Variant([], "Double")],
         1, "BadTypeMismatch", r"Times: expected Double\[\], got String\[1\]"),
        ("trajectory", [_Variant(["a"], "String"), _Variant([[0.0], [1.0]], "Double", True, [2, 1]),
                        _Variant([], "Double"), _Variant([], "Double")],
         1, "BadTypeMismatch", r"Times: expected Double\[\]"),
        ("trajectory", [_Variant(["a"], "String"), _Variant([0.0, 1.0], "Double"),
                        _Variant([], "Double"), _Variant([], "Double"), _Variant(1, "Int32")],
         4, "BadTypeMismatch", r"ContactMove: expected Boolean, got Int32 1"),
        ("trajectory", [_Variant(["a"], "String"), _Variant([0.0, 1.0], "Double"),
                        _Variant([], "Double")],
         None, "BadArgumentsMissing", r"expected 4 to 5 arguments .*\[ContactMove: Boolean\]\), got 3"),
    ],
)  # fmt: skip
def test_malformed_arguments_name_the_argument(key, args, index, code, needle):
    with pytest.raises(m.ArgumentError, match=needle) as info:
        m.parse_arguments(m.node(key), args)
    assert (info.value.index, info.value.code) == (index, code)


@pytest.mark.parametrize(
    ("times", "needle"),
    [
        ([0.0, 1e9], r"Times: the segment lasts 1e\+09 s, longer than 600 s"),
        (list(np.linspace(0.0, 0.001, 50)), "denser than 10000 Hz"),
        ([0.0] * (m.MAX_SAMPLES + 1), f"more than {m.MAX_SAMPLES}"),
    ],
)
def test_segments_are_bounded_in_duration_samples_and_rate(times, needle):
    n = len(times)
    with pytest.raises(m.ArgumentError, match=needle) as info:
        m.decode_segment(["a"], times, [0.0] * n, [0.0] * n)
    assert info.value.index == 1
