"""auvfleet certs (issue 22): a fleet CA and per-host certificates that zenoh's mutual TLS accepts,
and a host holding another fleet's certificate is refused."""
from __future__ import annotations

import stat

import pytest

pytest.importorskip("cryptography", reason="needs the [certs] extra (cryptography)")

from cryptography import x509                                        # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ec             # noqa: E402
from cryptography.x509.oid import ExtendedKeyUsageOID                 # noqa: E402

from comms.certs import CertsError, make_fleet_certs                 # noqa: E402


@pytest.mark.unit
def test_host_certificates_are_signed_by_the_fleet_ca_for_both_roles(tmp_path):
    w = make_fleet_certs(tmp_path, ["127.0.0.1", "host-b"], days=2)
    ca = x509.load_pem_x509_certificate(w["ca"].read_bytes())
    for host, san in (("127.0.0.1", x509.IPAddress), ("host-b", x509.DNSName)):
        cert = x509.load_pem_x509_certificate(w[host].read_bytes())
        assert cert.issuer == ca.subject
        ca.public_key().verify(cert.signature, cert.tbs_certificate_bytes, ec.ECDSA(cert.signature_hash_algorithm))
        names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value.get_values_for_type(san)
        assert [str(n) for n in names] == [host]
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(eku)
        assert stat.S_IMODE(w[f"{host}.key"].stat().st_mode) == 0o600


@pytest.mark.unit
def test_the_users_ca_signs_instead_and_bad_input_is_one_line(tmp_path, capsys):
    own = make_fleet_certs(tmp_path / "own", ["h1"])
    w = make_fleet_certs(tmp_path / "f", ["h2"], ca_cert=own["ca"], ca_key=own["ca.key"])
    assert "ca.key" not in w and w["ca"].read_bytes() == own["ca"].read_bytes()
    for hosts, kw, msg in ((["bad host"], {}, "not an IP address"), ([], {}, "at least one"),
                           (["h"], {"ca_cert": own["ca"]}, "both --ca-cert and --ca-key"),
                           (["h"], {"days": 0}, "--days")):
        with pytest.raises(CertsError, match=msg):
            make_fleet_certs(tmp_path / "x", hosts, **kw)
    from world.runtime.cli import main
    assert main(["certs", str(tmp_path / "c"), "--host", "no such host!"]) == 2
    assert capsys.readouterr().err.strip().startswith("error: host 'no such host!'")


@pytest.mark.integration
@pytest.mark.slow
def test_zenoh_mutual_tls_with_fleet_certs_and_a_foreign_certificate_refused(tmp_path):
    import zenoh
    from test_zenoh_config import exchange

    from comms.zenoh_config import ZenohParams, build_config, endpoint_for_run
    ours = make_fleet_certs(tmp_path / "fleet", ["127.0.0.1"])
    theirs = make_fleet_certs(tmp_path / "other", ["127.0.0.1"])

    def params(w, **kw):
        return ZenohParams(transport="tcp", tls_root_ca=str(w["ca"]), tls_cert=str(w["127.0.0.1"]),
                           tls_key=str(w["127.0.0.1.key"]), mtls=True, **kw)
    ep = endpoint_for_run(params(ours), tmp_path, "r1")
    assert ep.startswith("tls/127.0.0.1:")
    exchange(params(ours), ep)
    with zenoh.open(build_config(params(ours), role="router", endpoint=ep, run_id="r1")):
        with pytest.raises(zenoh.ZError):          # another fleet's certificate: refused at the handshake
            zenoh.open(build_config(params(theirs, connect_timeout_ms=0), role="client", endpoint=ep, run_id="r1"))
