"""A throw-away PKI for the TLS tests, made with the openssl commands docs/deployment.md gives."""

from __future__ import annotations

import shlex
import subprocess
from pathlib import Path

EXT = {  # rustls accepts X.509 v3 certificates only: every leaf gets its extensions
    "router": "basicConstraints=CA:FALSE\nkeyUsage=digitalSignature\n"
    "extendedKeyUsage=serverAuth\nsubjectAltName=DNS:emulator,DNS:localhost,IP:127.0.0.1\n",
    "agent-f1": "basicConstraints=CA:FALSE\nkeyUsage=digitalSignature\n"
    "extendedKeyUsage=clientAuth\nsubjectAltName=DNS:agent-f1\n",
}


# The commands docs/deployment.md gives (one CA; one certificate per process).
CA = "req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 \
-subj /CN=synform-ca -keyout ca.key -out ca.crt"
LEAF = (
    "req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj /CN={n} "
    "-keyout {n}.key -out {n}.csr",
    "x509 -req -in {n}.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 2 "
    "-extfile {n}.ext -out {n}.crt",
)


def _openssl(command: str, cwd: Path) -> None:
    subprocess.run(
        ["openssl", *shlex.split(command)], cwd=cwd, check=True, capture_output=True, timeout=30
    )


def make_pki(d: Path) -> Path:
    """A CA and certificates for the router and agent f1 in ``d`` (needs openssl)."""
    _openssl(CA, d)
    for name, ext in EXT.items():
        (d / f"{name}.ext").write_text(ext)
        for command in LEAF:
            _openssl(command.format(n=name), d)
    return d
