"""Certificates for zenoh's mutual TLS between hosts (issue 22): ``auvfleet certs``.

One fleet, one certificate authority: :func:`make_fleet_certs` writes ``ca.pem`` (and ``ca.key``,
unless the user's own CA is given) and, for every host, ``<host>.pem`` + ``<host>.key``: an ECDSA
P-256 key (PKCS#8 PEM, mode 0600) and a certificate signed by the CA whose subject alternative
name is the host (an IP address or a DNS name) with both server and client authentication, so a
router can listen and connect with the same pair. A router configured with ``[zenoh] tls_root_ca
= ca.pem, mtls = true`` accepts only peers and clients holding a certificate from that CA: a host
with another fleet's certificate is refused at the TLS handshake.

Needs the ``cryptography`` package (the ``certs`` extra).
"""
from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
from pathlib import Path

HOST_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9.\-]{0,252}$")


class CertsError(ValueError):
    """A one-line reason the certificates cannot be made (bad host name, missing package, bad CA)."""


def _crypto():
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    except ImportError:
        raise CertsError("auvfleet certs needs the cryptography package: pip install -e '.[certs]'") from None
    return x509, hashes, serialization, ec, ExtendedKeyUsageOID, NameOID


def _write_key(path: Path, key) -> None:
    _, _, serialization, _, _, _ = _crypto()
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)


def _san(host: str):
    x509 = _crypto()[0]
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def make_fleet_certs(out: Path, hosts: list[str], *, days: int = 30, fleet: str = "auvfleet",
                     ca_cert: Path | None = None, ca_key: Path | None = None) -> dict[str, Path]:
    """Write the CA (or use ``ca_cert``/``ca_key``) and one key pair per host into ``out``.
    Returns the written paths by name (``ca``, ``<host>``, ``<host>.key``)."""
    x509, hashes, serialization, ec, EKU, NameOID = _crypto()
    if not hosts:
        raise CertsError("give at least one --host")
    for h in hosts:
        if not HOST_RE.match(h):
            raise CertsError(f"host {h!r} is not an IP address or a DNS name")
    if not 1 <= days <= 3650:
        raise CertsError("--days must be in 1..3650")
    if (ca_cert is None) != (ca_key is None):
        raise CertsError("give both --ca-cert and --ca-key (the user's CA), or neither")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.timezone.utc) - dt.timedelta(minutes=5)
    written: dict[str, Path] = {}
    if ca_cert is None:
        ca_priv = ec.generate_private_key(ec.SECP256R1())
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"{fleet} fleet CA")])
        ca = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
              .public_key(ca_priv.public_key()).serial_number(x509.random_serial_number())
              .not_valid_before(now).not_valid_after(now + dt.timedelta(days=days))
              .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
              .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False,
                                           key_encipherment=False, data_encipherment=False, key_agreement=False,
                                           key_cert_sign=True, crl_sign=True, encipher_only=False,
                                           decipher_only=False), critical=True)
              .sign(ca_priv, hashes.SHA256()))
        _write_key(out / "ca.key", ca_priv)
        written["ca.key"] = out / "ca.key"
    else:
        assert ca_key is not None
        try:
            ca = x509.load_pem_x509_certificate(Path(ca_cert).read_bytes())
            ca_priv = serialization.load_pem_private_key(Path(ca_key).read_bytes(), password=None)
        except (OSError, ValueError, TypeError) as exc:
            raise CertsError(f"cannot read the CA: {exc}") from None
    (out / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    written["ca"] = out / "ca.pem"
    for h in hosts:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder()
                .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, h)]))
                .issuer_name(ca.subject).public_key(key.public_key())
                .serial_number(x509.random_serial_number())
                .not_valid_before(now).not_valid_after(now + dt.timedelta(days=days))
                .add_extension(x509.SubjectAlternativeName([_san(h)]), critical=False)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.ExtendedKeyUsage([EKU.SERVER_AUTH, EKU.CLIENT_AUTH]), critical=False)
                .sign(ca_priv, hashes.SHA256()))
        (out / f"{h}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(out / f"{h}.key", key)
        written[h], written[f"{h}.key"] = out / f"{h}.pem", out / f"{h}.key"
    return written
