"""``auvfleet certs OUTDIR``: the certificates of a fleet spread over hosts (mutual TLS between routers).

Writes a certificate authority and one certificate per host::

  OUTDIR/ca.pem, OUTDIR/ca.key          the fleet's CA (keep ca.key off the hosts)
  OUTDIR/<host>/ca.pem host.pem host.key  what host <host> needs (copy that folder to it)

Each host certificate names its address (and 127.0.0.1 / localhost, for the host's own vehicles) in
its subjectAltName. Hosts find their folder through ``AUVFLEET_CERTS`` (see
:mod:`world.runtime.placement`). Keys are ECDSA P-256; made with the ``cryptography`` package.
"""
from __future__ import annotations

import datetime
import ipaddress
import os
from pathlib import Path

CA_FILE, CERT_FILE, KEY_FILE = "ca.pem", "host.pem", "host.key"


class CertsError(ValueError):
    """Bad input for ``auvfleet certs`` (one line)."""


def _crypto():
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import NameOID
    except ImportError:
        raise CertsError("auvfleet certs needs the 'cryptography' package: pip install -e '.[cluster]' "
                         "(or make the CA with openssl, see the README)") from None
    return x509, hashes, serialization, ec, NameOID


def _write_key(path: Path, key, serialization) -> None:
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _san_entry(x509, text: str):
    try:
        return x509.IPAddress(ipaddress.ip_address(text))
    except ValueError:
        return x509.DNSName(text)


def make_certs(outdir: Path, hosts: list[str], *, days: int = 30, ca_name: str = "auvfleet fleet CA",
               force: bool = False) -> dict[str, Path]:
    """Write the CA and one certificate per host (an IP address or a DNS name); returns host -> folder."""
    x509, hashes, serialization, ec, NameOID = _crypto()
    if not hosts:
        raise CertsError("give at least one --host ADDRESS")
    if not isinstance(days, int) or days < 1:
        raise CertsError(f"--days must be >= 1, got {days!r}")
    outdir = Path(outdir)
    if (outdir / CA_FILE).exists() and not force:
        raise CertsError(f"{outdir}: already holds a CA ({CA_FILE}); choose another folder or --force")
    for h in hosts:
        if not h or "/" in h or h.startswith("."):
            raise CertsError(f"--host {h!r}: not an address or host name")
    outdir.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, ca_name)])
    ca = (x509.CertificateBuilder().subject_name(ca_subject).issuer_name(ca_subject)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(start).not_valid_after(end)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                       content_commitment=False, key_encipherment=False,
                                       data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    ca_pem = ca.public_bytes(serialization.Encoding.PEM)
    (outdir / CA_FILE).write_bytes(ca_pem)
    _write_key(outdir / "ca.key", ca_key, serialization)
    out = {}
    for h in hosts:
        key = ec.generate_private_key(ec.SECP256R1())
        names = [h] + [n for n in ("127.0.0.1", "localhost") if n != h]
        cert = (x509.CertificateBuilder()
                .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, h)]))
                .issuer_name(ca_subject).public_key(key.public_key())
                .serial_number(x509.random_serial_number()).not_valid_before(start).not_valid_after(end)
                .add_extension(x509.SubjectAlternativeName([_san_entry(x509, n) for n in names]), critical=False)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH,
                                                      x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .sign(ca_key, hashes.SHA256()))
        d = outdir / h
        d.mkdir(exist_ok=True)
        (d / CA_FILE).write_bytes(ca_pem)
        (d / CERT_FILE).write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(d / KEY_FILE, key, serialization)
        out[h] = d
    return out


def host_files(folder: Path) -> tuple[str, str, str]:
    """(ca.pem, host.pem, host.key) of a host's certificate folder; CertsError names what is missing."""
    folder = Path(folder)
    files = tuple(str(folder / n) for n in (CA_FILE, CERT_FILE, KEY_FILE))
    missing = [n for n, f in zip((CA_FILE, CERT_FILE, KEY_FILE), files) if not os.path.isfile(f)]
    if missing:
        raise CertsError(f"{folder}: no fleet certificate here (missing {', '.join(missing)}); "
                         "make them with auvfleet certs")
    return files  # type: ignore[return-value]


def cmd_certs(args) -> int:
    import sys
    try:
        made = make_certs(Path(args.outdir), list(args.host or []), days=args.days, force=args.force)
    except CertsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for h, d in made.items():
        print(f"auvfleet: {h}: {d}/ ({CA_FILE}, {CERT_FILE}, {KEY_FILE}): copy to that host, "
              "point AUVFLEET_CERTS at it", file=sys.stderr)
    print(f"auvfleet: CA in {Path(args.outdir) / CA_FILE} (keep ca.key private)", file=sys.stderr)
    return 0


def add_certs_parser(sub) -> None:
    p = sub.add_parser("certs", help="make the TLS certificates of a fleet over several hosts")
    p.add_argument("outdir")
    p.add_argument("--host", action="append", metavar="ADDRESS",
                   help="a host's address or name (repeat for each host)")
    p.add_argument("--days", type=int, default=30, help="validity (days)")
    p.add_argument("--force", action="store_true", help="overwrite a CA already in OUTDIR")
    p.set_defaults(fn=cmd_certs)
