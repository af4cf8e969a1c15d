"""The bridge protocol over real loopback sockets, against the closed-form toy cell.

Each test starts an EmulatedCell on an ephemeral port in background threads and
talks to it with the real client; short timeouts keep them fast.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time

import numpy as np
import pytest

from kickctl.backends.hardware import BridgeClient, BridgeError, EmergencyStop, HardwareBackend
from kickctl.backends.hardware.client import BridgeAuthError, BridgeUnavailable
from kickctl.backends.hardware.emulator import QUIET_TRACKER, EmulatedCell, Faults, serve_cli
from kickctl.backends.hardware.protocol import (
    PROTOCOL_VERSION, LineReader, auth_mac, encode, is_loopback, parse_address, read_token,
)
from kickctl.tasks import ROLLING, STAND
from tests.support.toy_cell import HOME, ToyGenerator, ToyWorld, toy_crossing

TOKEN = "correct-horse-battery-staple"


def executed_ids(cell):
    return [r["trial_id"] for r in cell.received if r["type"] == "execute" and r["action"] == "executed"]


def backend_for(cell, **kw):
    kw.setdefault("timeout", 2.0)
    kw.setdefault("give_up_after", 10.0)
    kw.setdefault("generator", ToyGenerator())
    return HardwareBackend(STAND, bridge=cell.address, **kw)


@pytest.fixture
def cell():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER).start()
    yield c
    c.stop()


# -- trials through the bridge --------------------------------------------------------
def test_trials_measure_the_true_crossing(cell):
    with backend_for(cell) as be:
        for h in [(0.0, 0.0), (0.2, 0.1), (-0.25, -0.2)]:
            out = be.trial((), h)
            q_end = ToyGenerator().joint_trajectory((), h)[1][-1]
            assert out.feasible and out.reason is None
            assert np.hypot(*(out.crossing - toy_crossing(q_end))) < 2e-3
            assert out.in_goal == STAND.goal.contains(*out.crossing)
            assert not out.info["duplicate"]
    assert len(cell.world.executed) == 3
    # the cell received the trajectories the generator made, exactly
    t, q = cell.world.executed[1]
    assert np.array_equal(q, ToyGenerator().joint_trajectory((), (0.2, 0.1))[1])


def test_rolling_task_is_refused_clearly():
    with pytest.raises(ValueError, match="only the stand task"):
        HardwareBackend(ROLLING, generator=ToyGenerator())


def test_unsafe_trajectory_is_refused_and_never_reaches_the_cell(cell):
    class Reckless(ToyGenerator):
        def joint_trajectory(self, x0, h, rate_hz=1000.0):
            t, q = super().joint_trajectory(x0, h, rate_hz)
            if h[0] > 0.25:                     # the same move in a tenth of the time
                q = q[::10]
                t = np.arange(len(q)) / rate_hz
            return t, q

    with backend_for(cell, generator=Reckless()) as be:
        ok = be.trial((), (0.1, 0.0))
        bad = be.trial((), (0.3, 0.0))
        ok2 = be.trial((), (0.2, 0.0))
    assert ok.feasible and ok2.feasible
    assert not bad.feasible and bad.reason == "refused"
    refusal = bad.info["refusal"]
    assert not refusal["ok"] and {v["kind"] for v in refusal["violations"]} >= {"velocity"}
    assert refusal["reason"].startswith("joint j0 velocity")
    # the cell saw two trajectories, both the safe ones
    assert len(executed_ids(cell)) == 2 and len(cell.world.executed) == 2
    assert all(np.max(np.abs(np.diff(q, axis=0))) * 1000 < 3.0 for _, q in cell.world.executed)
    assert all(r["type"] != "execute" or r["action"] == "executed" for r in cell.received)


def test_retried_trial_id_is_executed_once(cell):
    gen = ToyGenerator()
    t, q = gen.joint_trajectory((), (0.1, 0.1))
    client = BridgeClient(cell.address, timeout=2.0)
    first = client.execute("run-a-000001", t, q)
    again = client.execute("run-a-000001", t, q)
    assert not first["duplicate"] and again["duplicate"]
    assert again["tracker"] == first["tracker"] and again["execution"] == first["execution"]
    # a different trajectory under a used id is a conflict, not a kick
    with pytest.raises(BridgeError) as exc:
        client.execute("run-a-000001", t, q * 1.01)
    assert exc.value.code == "conflict"
    assert len(cell.world.executed) == 1 and executed_ids(cell) == ["run-a-000001"]
    # the stored result can be fetched without executing
    got = client.request("result", trial_id="run-a-000001")
    assert got["known"] and got["execution"] == 1
    assert not client.request("result", trial_id="nope")["known"]
    client.close()


def test_dropped_connection_loses_and_duplicates_nothing():
    statuses = []
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, faults=Faults.parse(["drop-after=2,4"])).start()
    try:
        with backend_for(c, on_status=lambda kind, msg: statuses.append(kind)) as be:
            hs = [(0.05 * i, 0.02 * i) for i in range(6)]
            outs = [be.trial((), h) for h in hs]
        assert all(o.feasible for o in outs)
        ids = [o.info["trial_id"] for o in outs]
        assert len(set(ids)) == 6
        # every trial executed exactly once, in order; the two cut-off ones were replayed
        assert executed_ids(c) == ids
        assert len(c.world.executed) == 6
        replayed = [r["trial_id"] for r in c.received if r.get("action") == "replayed"]
        assert replayed == [ids[1], ids[3]]
        assert [o.info["duplicate"] for o in outs] == [False, True, False, True, False, False]
        assert statuses.count("lost") >= 2 and statuses.count("reconnected") == 2
        for h, o in zip(hs, outs):
            q_end = ToyGenerator().joint_trajectory((), h)[1][-1]
            assert np.hypot(*(o.crossing - toy_crossing(q_end))) < 2e-3
    finally:
        c.stop()


def test_bridge_restart_mid_run_loses_and_duplicates_nothing(tmp_path):
    journal = tmp_path / "cell.jsonl"
    c1 = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, record=journal,
                      faults=Faults.parse(["crash-after=3"])).start()
    port = c1.port
    hs = [(0.04 * i, -0.03 * i) for i in range(6)]
    outs = []
    box = {}

    def restart_when_crashed():
        c1._crashed.wait(10)
        c1.stop()
        time.sleep(0.3)                         # the run is paused meanwhile
        box["cell"] = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, record=journal, port=port).start()

    th = threading.Thread(target=restart_when_crashed)
    th.start()
    lost = []
    try:
        with backend_for(c1, on_status=lambda k, m: lost.append(m) if k == "lost" else None) as be:
            for h in hs:
                outs.append(be.trial((), h))
    finally:
        th.join()
        box["cell"].stop()
    c2 = box["cell"]
    ids = [o.info["trial_id"] for o in outs]
    assert all(o.feasible for o in outs) and len(set(ids)) == 6
    # trial 3 ran on the first bridge (which crashed before replying); the restarted
    # bridge answered its retry from the journal and ran trials 4-6
    assert executed_ids(c1) == ids[:3] and executed_ids(c2) == ids[3:]
    assert [r["trial_id"] for r in c2.received if r.get("action") == "replayed"] == [ids[2]]
    assert len(c1.world.executed) + len(c2.world.executed) == 6
    assert outs[2].info["duplicate"] and lost
    # the journal holds one result per trial
    results = [json.loads(line) for line in journal.read_text().splitlines()]
    assert [r["trial_id"] for r in results if r["event"] == "result"] == ids


def test_waiting_for_the_ball_is_reported():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, faults=Faults.parse(["slow-reset=0.4"])).start()
    said = []
    try:
        with backend_for(c, on_status=lambda k, m: said.append((k, m))) as be:
            be.client.poll_interval = 0.05
            t0 = time.monotonic()
            a = be.trial((), (0.0, 0.0))
            b = be.trial((), (0.1, 0.0))
            elapsed = time.monotonic() - t0
        assert a.feasible and b.feasible
        waits = [m for k, m in said if k == "waiting"]
        assert len(waits) == 1 and "ball to be put back" in waits[0]
        assert ("ready" in [k for k, _ in said])
        assert elapsed >= 0.4                   # the second trial really waited
    finally:
        c.stop()


def test_emergency_stop_stops_the_run():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, faults=Faults.parse(["estop-at=2"])).start()
    try:
        with backend_for(c) as be:
            assert be.trial((), (0.0, 0.0)).feasible
            with pytest.raises(EmergencyStop, match="emergency stop"):
                be.trial((), (0.1, 0.0))
            with pytest.raises(EmergencyStop):
                be.trial((), (0.2, 0.0))        # stays stopped; nothing else is sent
        assert len(c.world.executed) == 2      # the stopped one ran halfway
        assert len(c.world.executed[1][0]) < len(ToyGenerator().joint_trajectory((), (0.1, 0.0))[0])
    finally:
        c.stop()


def test_unreachable_bridge_gives_up_after_the_deadline():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                   # nothing listens there now
    be = HardwareBackend(STAND, bridge=f"tcp://127.0.0.1:{port}", generator=ToyGenerator(),
                         timeout=0.5, give_up_after=0.5)
    with pytest.raises(BridgeUnavailable):
        be.trial((), (0.0, 0.0))


def test_slow_replies_time_out_and_are_retried():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, faults=Faults.parse(["delay=0.6"])).start()
    try:
        client = BridgeClient(c.address, timeout=0.3, give_up_after=3.0)
        with pytest.raises(TimeoutError):
            client.connect()
        client.timeout = 2.0
        st = client.status()
        assert st["state"] == "ready" and st["q"] == HOME.tolist()
        client.close()
    finally:
        c.stop()


# -- dry run ----------------------------------------------------------------------------
def test_check_trajectory_uses_the_cell_and_sends_nothing(cell):
    with backend_for(cell) as be:
        res = be.check_trajectory((), (0.1, 0.1))
        assert res.ok and res.limits_source == "toy cell" and not res.notes
        out_of_box = be.check_trajectory((), (5.0, 0.0))
        assert not out_of_box.ok and "parameter space" in out_of_box.reason
    assert not [r for r in cell.received if r["type"] == "execute"]
    assert cell.world.executed == []


def test_check_trajectory_without_a_bridge_uses_lbr4_defaults():
    be = HardwareBackend(STAND, bridge="tcp://127.0.0.1:1", generator=ToyGenerator(), timeout=0.3)
    res = be.check_trajectory((), (0.1, 0.1))
    assert res.limits_source == "KUKA LBR4+ defaults"
    assert any("no bridge reachable" in n for n in res.notes)
    d = res.to_dict()
    assert set(d) >= {"ok", "reason", "violations", "notes"} and d["ok"] == res.ok


# -- protocol, addresses and tokens -------------------------------------------------------
def test_addresses_and_loopback():
    assert parse_address("tcp://127.0.0.1:47300") == parse_address("127.0.0.1:47300")
    a = parse_address("tcp://[::1]:5")
    assert (a.host, a.port) == ("::1", 5)
    for bad in ("udp://x:1", "tcp://host", "tcp://h:notaport", "tcp://h:70000"):
        with pytest.raises(ValueError):
            parse_address(bad)
    assert is_loopback("127.0.0.1") and is_loopback("127.3.4.5") and is_loopback("::1")
    assert is_loopback("localhost") and not is_loopback("0.0.0.0") and not is_loopback("10.0.0.2")


def test_non_loopback_bind_without_token_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("KICKCTL_BRIDGE_TOKEN", raising=False)
    with pytest.raises(PermissionError, match="without a token"):
        EmulatedCell(ToyWorld, host="0.0.0.0")
    assert serve_cli(True, "0.0.0.0", 0, [], None, None, False) == 2
    assert "without a token" in capsys.readouterr().err
    # and the client will not talk to a non-loopback bridge without one
    with pytest.raises(BridgeAuthError, match="token is required"):
        BridgeClient("tcp://192.0.2.7:47300")
    # a token makes both possible (the bind itself is allowed)
    c = EmulatedCell(ToyWorld, host="0.0.0.0", token=TOKEN)
    c.stop()
    assert serve_cli(False, "127.0.0.1", 0, [], None, None, False) == 2


def test_token_files_and_environment(tmp_path):
    f = tmp_path / "token"
    f.write_text(TOKEN + "\n")
    os.chmod(f, 0o600)
    assert read_token(f, env={}) == TOKEN
    os.chmod(f, 0o644)
    with pytest.raises(ValueError, match="readable by others"):
        read_token(f, env={})
    assert read_token(None, env={"KICKCTL_BRIDGE_TOKEN": TOKEN}) == TOKEN
    assert read_token(None, env={}) is None
    with pytest.raises(ValueError, match="at least 16"):
        read_token(None, env={"KICKCTL_BRIDGE_TOKEN": "short"})


def test_token_authentication():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, token=TOKEN).start()
    try:
        good = BridgeClient(c.address, token=TOKEN, timeout=2.0)
        assert good.status()["state"] == "ready"
        good.close()
        wrong = BridgeClient(c.address, token="x" * 20, timeout=2.0)
        with pytest.raises(BridgeAuthError, match="refused the token") as exc:
            wrong.connect()
        assert exc.value.code == "unauthorized"
        none = BridgeClient(c.address, timeout=2.0)
        with pytest.raises(BridgeAuthError, match="requires a token and none was given.*KICKCTL_BRIDGE_TOKEN"):
            none.connect()
        # raw: nothing but hello works before authenticating; the token never crosses the wire
        with socket.create_connection(("127.0.0.1", c.port), timeout=2) as s:
            r = LineReader(s)
            s.sendall(encode({"type": "hello", "seq": 1, "protocol": PROTOCOL_VERSION}))
            hello = r.read()
            assert hello["auth_required"] and len(hello["nonce"]) >= 16
            s.sendall(encode({"type": "execute", "seq": 2, "trial_id": "x", "t": [0, 1], "q": [[0] * 7] * 2}))
            assert r.read()["error"]["code"] == "unauthorized"
        assert c.world.executed == []
    finally:
        c.stop()


def test_protocol_errors(cell):
    with socket.create_connection(("127.0.0.1", cell.port), timeout=2) as s:
        r = LineReader(s)
        s.sendall(encode({"type": "status", "seq": 1}))
        assert r.read()["error"]["code"] == "bad_request"           # hello first
        s.sendall(encode({"type": "hello", "seq": 2, "protocol": 99}))
        err = r.read()
        assert not err["ok"] and err["error"]["code"] == "version" and err["seq"] == 2
        s.sendall(encode({"type": "hello", "seq": 3, "protocol": PROTOCOL_VERSION}))
        assert r.read()["ok"]
        s.sendall(encode({"type": "teleport", "seq": 4}))
        assert r.read()["error"]["code"] == "unknown_type"
        s.sendall(encode({"type": "execute", "seq": 5, "trial_id": "z", "t": [0, 0.001],
                          "q": [[0] * 6] * 2}))
        assert r.read()["error"]["code"] == "refused"                # the bridge's own check
        s.sendall(encode({"type": "describe", "seq": 6}))
        cell_desc = r.read()["cell"]
        assert cell_desc["controller_rate_hz"] == 1000.0 and cell_desc["tracker"]["rate_hz"] == 120.0
        assert cell_desc["joints"]["source"] == "toy cell"
    assert cell.world.executed == []


def test_fault_strings():
    f = Faults.parse(["drop-after=3,5", "delay=0.5,estop-at=7", "slow-reset=2", "crash-after=9"])
    assert f.drop_after == {3, 5} and f.delay == 0.5 and f.estop_at == 7 and f.slow_reset == 2
    assert f.crash_after == 9
    for bad in ("drop-after=0", "delay=-1", "boom=1", "delay"):
        with pytest.raises(ValueError):
            Faults.parse([bad])


# -- outcomes the tracker cannot measure ------------------------------------------------------
class _ScrambledWorld(ToyWorld):
    """The tracker loses the ball after the kick: positions scattered at random."""

    def execute(self, t, q):
        out = super().execute(t, q)
        rng = np.random.default_rng(0)
        bp = out["ball_pos"].copy()
        after = out["ball_t"] > 0.32
        bp[after] = rng.uniform([0, -1, 0], [4, 1, 1.5], size=(int(after.sum()), 3))
        out["ball_pos"] = bp
        return out


class _StillWorld(ToyWorld):
    """The foot misses: the ball stays on the stand."""

    def execute(self, t, q):
        out = super().execute(t, q)
        out["ball_pos"] = np.tile(out["ball_pos"][0], (len(out["ball_t"]), 1))
        return out


@pytest.mark.parametrize("world, reason", [(_ScrambledWorld, "tracking"), (_StillWorld, "missed")])
def test_unmeasurable_flights_are_infeasible(world, reason):
    c = EmulatedCell(world, tracker=QUIET_TRACKER).start()
    try:
        with backend_for(c) as be:
            out = be.trial((), (0.1, 0.1), record=True)
        assert not out.feasible and out.reason == reason
        assert np.all(np.isnan(out.crossing))
        assert out.info["fit"]["reason"] == reason and out.info["fit"]["detail"]
        # the raw frames come back in the world frame (the tracker's frame is y-up)
        assert np.allclose(out.info["ball_pos"][0], [0.0, 0.0, 0.2], atol=1e-9)
    finally:
        c.stop()


def test_emulated_tracker_noise_is_reproducible_across_cells_and_sessions():
    from kickctl.backends.hardware.emulator import NOISY_TRACKER

    frames = []
    for seed in (5, 5, 6):
        c = EmulatedCell(ToyWorld, tracker=NOISY_TRACKER, seed=seed).start()
        try:
            with backend_for(c) as be:
                frames.append([be.trial((), (0.1, 0.1), record=True).info["ball_pos"] for _ in range(2)])
        finally:
            c.stop()
    same = lambda a, b: np.array_equal(a, b, equal_nan=True)
    assert same(frames[0][0], frames[1][0]) and same(frames[0][1], frames[1][1])
    assert not same(frames[0][0], frames[0][1])       # a repeated kick gets fresh noise
    assert not same(frames[0][0], frames[2][0])       # another seed, other noise
    assert np.isnan(frames[0][0]).any()               # noisy indeed: some frames dropped


# -- fuzzing the bridge: every bad input gets a reply or a closed connection, never a crash --------

def _raw(cell, timeout=3.0):
    s = socket.create_connection(("127.0.0.1", cell.port), timeout=timeout)
    return s, LineReader(s)


def _hello(s, r, seq=1):
    s.sendall(encode({"type": "hello", "seq": seq, "protocol": PROTOCOL_VERSION}))
    return r.read()


def _still_serves(cell):
    s, r = _raw(cell)
    with s:
        assert _hello(s, r)["ok"]
        s.sendall(encode({"type": "status", "seq": 2}))
        assert r.read()["state"] == "ready"


def test_fuzz_garbage_bytes_get_bad_request_and_the_connection_goes_on(cell):
    s, r = _raw(cell)
    with s:
        s.sendall(b"\x00\xff\xfe garbage {{{ not json\n")
        err = r.read()
        assert not err["ok"] and err["error"]["code"] == "bad_request" and err["seq"] is None
        s.sendall(b"[1, 2, 3]\n")                              # JSON, but not an object
        assert r.read()["error"]["code"] == "bad_request"
        assert _hello(s, r, seq=7)["seq"] == 7                   # the same connection still works
    _still_serves(cell)


def test_fuzz_line_over_the_size_limit_is_refused_and_closed():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, max_message=4096).start()
    try:
        s, r = _raw(c)
        with s:
            s.sendall(b'{"type": "hello", "seq": 1, "pad": "' + b"x" * 20000)   # no newline yet
            err = r.read()
            assert err["error"]["code"] == "bad_request" and "longer than 4096" in err["error"]["message"]
            with pytest.raises(ConnectionError):
                r.read()                                          # then the bridge closes it
        _still_serves(c)
    finally:
        c.stop()
    from kickctl.backends.hardware.protocol import MAX_MESSAGE

    assert EmulatedCell.__init__.__kwdefaults__["max_message"] == MAX_MESSAGE == 64 * 1024 * 1024


def test_fuzz_deep_nesting_gets_bad_request_not_a_traceback(cell, caplog):
    s, r = _raw(cell)
    with s:
        assert _hello(s, r)["ok"]
        s.sendall(b'{"type": "status", "seq": 2, "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}\n")
        err = r.read()
        assert err["error"]["code"] == "bad_request" and "nested too deeply" in err["error"]["message"]
        s.sendall(encode({"type": "status", "seq": 3}))
        assert r.read()["seq"] == 3                               # the connection survives
    assert "Traceback" not in caplog.text and "RecursionError" not in caplog.text


@pytest.mark.parametrize("seq", ["1", 1.5, True, None, [1]])
def test_fuzz_a_seq_that_is_not_an_integer_gets_bad_request(cell, seq):
    s, r = _raw(cell)
    with s:
        msg = {"type": "hello", "protocol": PROTOCOL_VERSION}
        if seq is not None:
            msg["seq"] = seq
        s.sendall(encode(msg))
        err = r.read()
        assert not err["ok"] and err["error"]["code"] == "bad_request" and "seq" in err["error"]["message"]
        s.sendall(encode({"type": 5, "seq": 1}))
        assert r.read()["error"]["code"] == "bad_request"          # a type that is not a string too


def test_fuzz_requests_before_hello_are_refused(cell):
    s, r = _raw(cell)
    with s:
        for i, kind in enumerate(("status", "describe", "auth", "estop", "execute"), start=1):
            s.sendall(encode({"type": kind, "seq": i, "trial_id": "t", "t": [0, 1], "q": [[0] * 7] * 2}))
            err = r.read()
            assert err["seq"] == i and err["error"]["code"] == "bad_request" and "hello" in err["error"]["message"]
    assert cell.world.executed == [] and cell.state == "ready"


def test_fuzz_wrong_mac_is_unauthorized_and_moves_nothing():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, token=TOKEN).start()
    try:
        s, r = _raw(c)
        with s:
            hello = _hello(s, r)
            for i, mac in enumerate(["", "00" * 32, "x" * 1000, auth_mac("another-token-of-16+", hello["nonce"])]):
                s.sendall(encode({"type": "auth", "seq": 10 + i, "mac": mac}))
                assert r.read()["error"]["code"] == "unauthorized"
            s.sendall(encode({"type": "execute", "seq": 20, "trial_id": "x", "t": [0, 1], "q": [[0] * 7] * 2}))
            assert r.read()["error"]["code"] == "unauthorized"
        assert c.world.executed == []
    finally:
        c.stop()


def test_fuzz_200_idle_connections_do_not_stop_a_new_hello(cell):
    held = [socket.create_connection(("127.0.0.1", cell.port), timeout=3) for _ in range(200)]
    try:
        for s in held[:50]:
            s.sendall(b'{"type": "hel')                           # half a message, then silence
        t0 = time.monotonic()
        _still_serves(cell)
        assert time.monotonic() - t0 < 10
    finally:
        for s in held:
            s.close()


def test_journal_holds_every_request_received(tmp_path):
    journal = tmp_path / "cell.jsonl"
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, token=TOKEN, record=journal).start()
    try:
        cl = BridgeClient(c.address, token=TOKEN, timeout=2.0)
        cl.status()
        cl.estop()
        cl._call("bye", {})
        s, r = _raw(c)
        with s:
            s.sendall(b"garbage\n")
            r.read()
    finally:
        c.stop()
    got = [json.loads(line) for line in journal.read_text().splitlines()]
    kinds = [g["type"] for g in got if g["event"] == "received"]
    assert kinds == ["hello", "auth", "describe", "status", "estop", "bye", None]
    assert got[-1]["action"] == "bad_request"
    assert "mac" not in journal.read_text()                       # the proof of the token is not kept


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(8)
