"""TLS with client certificates (mutual TLS), as ``armctl serve`` needs off the loopback.

The test makes its own small PKI with the ``openssl`` command line (a CA, the server's and a
client's certificate; a second CA and a certificate of its own), serves an arm in this process
(its simulated wire watched here) with Zenoh's TLS configuration requiring client certificates,
on an explicit ``tls/127.0.0.1:PORT`` endpoint, and runs each client in its own process (its own
Zenoh session), as ``armctl --zenoh-config FILE --remote lab/arm1 ...``. A client with a
certificate of the CA reads the state and commands the arm; one without a certificate, or with
one of another CA, reaches nothing, the arm's goals on the wire do not change, and Zenoh's log
line on the server says why it refused the handshake. The config lines are the ones
docs/security.md gives."""

from __future__ import annotations

import json
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.remote.conftest import SO101, armctl, free_port

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None,
                                reason="needs the openssl command line to make certificates")


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_pki(d: Path) -> Path:
    """ca.pem, other-ca.pem; server.{key,pem} and client.{key,pem} signed by ca; rogue.*
    signed by other-ca. EC P-256 keys, valid one day; the server's names 127.0.0.1 and
    localhost (Zenoh checks the name it connects to: ``verify_name_on_connect``)."""
    d.mkdir(parents=True, exist_ok=True)
    for ca in ("ca", "other-ca"):
        _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                 "-nodes", "-keyout", f"{ca}.key", "-out", f"{ca}.pem", "-days", "1",
                 "-subj", f"/CN=armctl test {ca}", cwd=d)
    (d / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                               "basicConstraints=CA:FALSE\n"
                               "extendedKeyUsage=serverAuth,clientAuth\n")
    for name, ca in (("server", "ca"), ("client", "ca"), ("rogue", "other-ca")):
        _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
                 "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}", cwd=d)
        _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey",
                 f"{ca}.key", "-CAcreateserial", "-out", f"{name}.pem", "-days", "1",
                 "-extfile", "ext.cnf", cwd=d)
    return d


def zenoh_config(d: Path, *, listen: list[str], connect: list[str], cert: str | None,
                 ca: str = "ca", mtls: bool = True) -> dict[str, Any]:
    """The Zenoh config of docs/security.md: ``cert`` is the key pair this side presents (None:
    none), ``ca`` the CA it trusts."""
    tls: dict[str, Any] = {"root_ca_certificate": str(d / f"{ca}.pem"), "enable_mtls": mtls}
    if cert is not None:
        tls.update(listen_private_key=str(d / f"{cert}.key"),
                   listen_certificate=str(d / f"{cert}.pem"),
                   connect_private_key=str(d / f"{cert}.key"),
                   connect_certificate=str(d / f"{cert}.pem"))
    return {"mode": "peer", "scouting": {"multicast": {"enabled": False}},
            "listen": {"endpoints": listen}, "connect": {"endpoints": connect},
            "transport": {"link": {"tls": tls}}}


def write(path: Path, cfg: dict[str, Any]) -> Path:
    path.write_text(json.dumps(cfg, indent=1))
    return path


@pytest.fixture
def tls_served(tmp_path: Path) -> Iterator[tuple[Any, Any, str, Path]]:
    """(arm, server, endpoint, pki dir): an arm served with client certificates required."""
    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.remote.net import open_session
    from armctl.remote.server import ArmServer

    pki = make_pki(tmp_path / "pki")
    ep = f"tls/127.0.0.1:{free_port()}"
    cfg = write(tmp_path / "server.json5", zenoh_config(pki, listen=[ep], connect=[],
                                                        cert="server"))
    arm = Arm.from_config(SO101, dry_run=True, clock=RealClock())
    session = open_session(config_file=cfg, serving=True)
    arm.open()
    server = ArmServer(arm, session, "lab/arm1", say=lambda m: None, hold_after=2.0,
                       lease_ttl=5.0)
    stop = threading.Event()
    loop = threading.Thread(target=server.serve, kwargs={"until": stop.is_set}, daemon=True)
    loop.start()
    try:
        yield arm, server, ep, pki
    finally:
        stop.set()
        loop.join(timeout=5)
        server.close()
        arm.close()
        session.close()


def goal_ticks(arm: Any) -> tuple[int, ...]:
    wire = arm.bus.sim
    return tuple(int(wire.servos[sid].peek("goal_position")) for sid in arm.joints.ids)


def test_client_certificates_let_in_only_the_cas_clients(tls_served: Any, tmp_path: Path,
                                                         capfd: pytest.CaptureFixture[str]
                                                         ) -> None:
    arm, server, ep, pki = tls_served
    good = write(tmp_path / "client.json5", zenoh_config(pki, listen=[], connect=[ep],
                                                         cert="client"))
    # a certificate of the CA: reads the state, and commands the arm
    r = armctl("--zenoh-config", str(good), "--remote", "lab/arm1", "--json", "status",
               endpoint=ep)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["name"] == "lab/arm1"
    before = goal_ticks(arm)
    r = armctl("--zenoh-config", str(good), "--remote", "lab/arm1", "jog", "shoulder_pan", "5",
               endpoint=ep)
    assert r.returncode == 0, r.stderr
    moved = goal_ticks(arm)
    assert moved != before
    assert arm.joints.to_angles(list(moved))[0] - arm.joints.to_angles(list(before))[0] == \
        pytest.approx(0.0873, abs=0.005)  # 5 deg, on the wire
    capfd.readouterr()  # what was logged so far is not about the refusals below

    refused = {
        # TLS, trusting the right CA, but no certificate of its own
        "no certificate": (zenoh_config(pki, listen=[], connect=[ep], cert=None, mtls=False),
                           "peer sent no certificates"),
        # a certificate the server's CA never signed
        "another CA's certificate": (zenoh_config(pki, listen=[], connect=[ep], cert="rogue"),
                                     "invalid peer certificate: UnknownIssuer"),
        # a good certificate, but trusting only another CA: the client refuses the server
        "a client trusting another CA": (zenoh_config(pki, listen=[], connect=[ep],
                                                      cert="client", ca="other-ca"),
                                         "received fatal alert: UnknownCA"),
    }
    for what, (cfg, line) in refused.items():
        path = write(tmp_path / f"{what.replace(' ', '-')}.json5", cfg)
        for args in (("--json", "status"), ("jog", "shoulder_pan", "5"), ("stop",)):
            r = armctl("--zenoh-config", str(path), "--remote", "lab/arm1", *args,
                       endpoint=ep, timeout=60)
            assert r.returncode == 6, (what, args, r.stdout, r.stderr)
            assert "no served arm answers as lab/arm1" in r.stderr and "Traceback" not in \
                r.stderr, (what, r.stderr)
            assert "joints" not in r.stdout  # no state: it got nothing (--json: the error)
        assert goal_ticks(arm) == moved, what  # nothing reached the bus
        # the server's log (Zenoh's, on its standard output) names the refusal
        deadline = time.monotonic() + 5
        out = ""
        while line not in out and time.monotonic() < deadline:
            time.sleep(0.1)
            out += capfd.readouterr().out
        assert line in out, (what, out)
    assert server.refused == 0  # refused by TLS, before a payload reached armctl


def test_the_mtls_config_passes_the_off_loopback_rule(tmp_path: Path) -> None:
    """The same server config with an endpoint off the loopback: ``armctl serve`` accepts it
    (client certificates), and refuses it with ``enable_mtls`` false and no password."""
    from armctl.errors import ConfigError
    from armctl.remote.net import check_exposure, load_config

    pki = make_pki(tmp_path / "pki")
    ep = "tls/192.0.2.10:7447"  # never opened: only the rule is checked
    ok = write(tmp_path / "mtls.json5", zenoh_config(pki, listen=[ep], connect=[],
                                                     cert="server"))
    check_exposure(load_config(ok), [ep], from_file=True)
    no = write(tmp_path / "tls-only.json5", zenoh_config(pki, listen=[ep], connect=[],
                                                         cert="server", mtls=False))
    with pytest.raises(ConfigError, match="neither TLS client certificates nor user/password"):
        check_exposure(load_config(no), [ep], from_file=True)
