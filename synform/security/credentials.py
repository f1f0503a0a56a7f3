"""Per-process credentials: passwords and TLS files written to a secrets folder, and the Zenoh
configuration overlay each process loads from it (``--secrets DIR``).
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from synform.scenario.schema import Scenario
from synform.security.acl import ROUTER, access_control, client_processes

DICTIONARY_FILE = "usrpwd.txt"  # the router's user:password dictionary, beside its config


PASSWORD_BYTES = 32  # 256 random bits per password


class SecurityError(ValueError):
    """A secrets directory or file that cannot be used; the message is one line."""


MAX_SHARDS = 64  # shards a secrets folder's access control knows by Zenoh id


def mesh_zid(password: str, index: int) -> str:
    """The Zenoh id of emulator shard ``index``: derived from the router's password, so
    only the holders of the router's file know it before a shard reveals it (hex, no
    leading zero, as Zenoh wants)."""
    return "1" + hashlib.sha256(f"{password}/{index}".encode()).hexdigest()[:31]


def mesh_zids(password: str) -> list[str]:
    return [mesh_zid(password, i) for i in range(1, MAX_SHARDS + 1)]


def router_overlay(scn: Scenario, dictionary_file: str | Path, password: str) -> dict[str, Any]:
    """The router checks logins against ``dictionary_file`` and, as a shard of a mesh, logs
    in to the other shards as ``emulator`` with ``password``."""
    usrpwd = {"dictionary_file": str(dictionary_file), "user": ROUTER, "password": password}
    return {
        "transport": {"auth": {"usrpwd": usrpwd}},
        "access_control": access_control(scn, mesh_zids(password)),
    }


def shard_overlay(overlay: Mapping[str, Any], index: int) -> dict[str, Any]:
    """The router ``overlay`` for shard ``index`` of a mesh: with its Zenoh id."""
    if not 1 <= index <= MAX_SHARDS:
        raise SecurityError(f"--shard: a secured mesh has at most {MAX_SHARDS} shards")
    password = overlay["transport"]["auth"]["usrpwd"]["password"]
    return {**overlay, "id": mesh_zid(password, index)}


def client_overlay(process: str, password: str) -> dict[str, Any]:
    return {"transport": {"auth": {"usrpwd": {"user": process, "password": password}}}}


def tls_router_overlay(
    cert_file: str | Path, key_file: str | Path, client_ca_file: str | Path | None = None
) -> dict[str, Any]:
    """The router's ``transport.link.tls`` for ``tls/`` endpoints; with ``client_ca_file``,
    mutual TLS: only clients holding a certificate that CA signed may connect."""
    tls: dict[str, Any] = {
        "listen_certificate": str(cert_file),
        "listen_private_key": str(key_file),
    }
    if client_ca_file is not None:
        tls.update(root_ca_certificate=str(client_ca_file), enable_mtls=True)
    return {"transport": {"link": {"tls": tls}}}


def tls_client_overlay(
    ca_file: str | Path, cert_file: str | Path | None = None, key_file: str | Path | None = None
) -> dict[str, Any]:
    """A client's ``transport.link.tls``: trust ``ca_file`` (the router's certificate must
    name the host in the endpoint); with a certificate and key, present them (mTLS)."""
    tls: dict[str, Any] = {"root_ca_certificate": str(ca_file)}
    if (cert_file is None) != (key_file is None):
        raise SecurityError("tls: a client certificate needs its key, and a key its certificate")
    if cert_file is not None:
        tls.update(
            connect_certificate=str(cert_file), connect_private_key=str(key_file), enable_mtls=True
        )
    return {"transport": {"link": {"tls": tls}}}


def merge_config(base: Mapping[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``overlay`` merged in, maps recursively (the overlay wins)."""
    out = dict(base)
    for key, value in overlay.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_config(out[key], value)
        else:
            out[key] = value
    return out


def new_passwords(scn: Scenario) -> dict[str, str]:
    """A fresh random password for every client process and for the router's logins to
    the other shards of a mesh (URL-safe: never a ``:``)."""
    return {p: secrets.token_urlsafe(PASSWORD_BYTES) for p in (ROUTER, *client_processes(scn))}


def process_file(secrets_dir: Path, process: str) -> Path:
    return secrets_dir / f"{process}.json"


def _write_private(path: Path, text: str) -> None:
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        os.fchmod(f.fileno(), 0o600)  # an existing file keeps its mode through O_CREAT
        f.write(text)


def write_secrets(scn: Scenario, secrets_dir: Path) -> dict[str, Path]:
    """Write fresh credentials and the router's config; the file of each process
    (``emulator`` included) by process name."""
    pw = new_passwords(scn)
    secrets_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
    _write_private(secrets_dir / DICTIONARY_FILE, "".join(f"{u}:{p}\n" for u, p in pw.items()))
    files = {ROUTER: process_file(secrets_dir, ROUTER)}
    _write_private(files[ROUTER], _dumps(router_overlay(scn, DICTIONARY_FILE, pw.pop(ROUTER))))
    for process, password in pw.items():
        files[process] = process_file(secrets_dir, process)
        _write_private(files[process], _dumps(client_overlay(process, password)))
    return files


def _dumps(obj: object) -> str:
    return json.dumps(obj, indent=2) + "\n"


def _only(obj: object, keys: set[str], where: str) -> dict[str, Any]:
    """``obj`` as a map holding exactly ``keys`` (an unknown key is an error, not ignored)."""
    if not isinstance(obj, dict):
        raise SecurityError(f"{where}: expected a map")
    if set(obj) != keys:
        extra, missing = sorted(set(obj) - keys), sorted(keys - set(obj))
        what = f"unknown key {extra[0]!r}" if extra else f"missing key {missing[0]!r}"
        raise SecurityError(f"{where}: {what}")
    return obj


TLS_FILES = (  # the keys of transport.link.tls that name a file (tls_*_overlay)
    "listen_certificate",
    "listen_private_key",
    "root_ca_certificate",
    "connect_certificate",
    "connect_private_key",
)


def _check_tls(link: object, secrets_dir: Path, where: str) -> None:
    """An optional ``transport.link.tls`` added by hand (docs/deployment.md): only the keys
    :func:`tls_router_overlay` and :func:`tls_client_overlay` write; files relative to
    ``secrets_dir`` made absolute."""
    tls = _only(link, {"tls"}, f"{where}.link")["tls"]
    if not isinstance(tls, dict):
        raise SecurityError(f"{where}.link.tls: expected a map")
    for key, value in tls.items():
        if key == "enable_mtls":
            if not isinstance(value, bool):
                raise SecurityError(f"{where}.link.tls.enable_mtls: expected true or false")
            continue
        if key not in TLS_FILES:
            raise SecurityError(f"{where}.link.tls: unknown key {key!r}")
        file = secrets_dir / str(value)
        if not file.is_file():
            raise SecurityError(f"{where}.link.tls.{key}: {file}: no such file")
        tls[key] = str(file.resolve())


def load_overlay(secrets_dir: Path, process: str) -> dict[str, Any]:
    """The Zenoh config overlay of ``process`` from a directory written by
    :func:`write_secrets`, checked; the router's dictionary path (and any TLS file
    added by hand) made absolute."""
    path = process_file(secrets_dir, process)
    try:
        obj = json.loads(path.read_text())
    except FileNotFoundError:
        raise SecurityError(f"{path}: no such file (run `synform deploy secrets`)") from None
    except PermissionError:
        raise SecurityError(f"{path}: not readable by this user") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SecurityError(f"{path}: not JSON ({exc})") from None
    top = {"transport", "access_control"} if process == ROUTER else {"transport"}
    root = _only(obj, top, str(path))
    link = {"link"} & set(root["transport"]) if isinstance(root["transport"], dict) else set()
    transport = _only(root["transport"], {"auth", *link}, f"{path}: transport")
    if link:
        _check_tls(transport["link"], secrets_dir, f"{path}: transport")
    usrpwd = _only(transport["auth"], {"usrpwd"}, f"{path}: transport.auth")["usrpwd"]
    where = f"{path}: transport.auth.usrpwd"
    if process == ROUTER:
        _only(usrpwd, {"dictionary_file", "user", "password"}, where)
        if not isinstance(root["access_control"], dict):
            raise SecurityError(f"{path}: access_control: expected a map")
        dictionary = secrets_dir / str(usrpwd["dictionary_file"])
        if not dictionary.is_file():
            raise SecurityError(f"{where}.dictionary_file: {dictionary}: no such file")
        usrpwd["dictionary_file"] = str(dictionary.resolve())
        return root
    _only(usrpwd, {"user", "password"}, where)
    if usrpwd["user"] != process:
        raise SecurityError(f"{where}.user: expected {process!r}, got {usrpwd['user']!r}")
    if not isinstance(usrpwd["password"], str) or not usrpwd["password"]:
        raise SecurityError(f"{where}.password: expected a non-empty string")
    return root


def check_router_overlay(scn: Scenario, overlay: Mapping[str, Any], secrets_dir: Path) -> None:
    """The router's access control must be the one ``scn`` calls for: a folder made for
    another scenario (other robots, another fleet) would refuse the fleet's own puts."""
    password = overlay.get("transport", {}).get("auth", {}).get("usrpwd", {}).get("password", "")
    if overlay.get("access_control") != access_control(scn, mesh_zids(password)):
        raise SecurityError(
            f"{process_file(secrets_dir, ROUTER)}: access_control is not the one scenario "
            f"{scn.name!r} (fleet {scn.fleet!r}, robots {', '.join(scn.robots)}) needs: "
            f"regenerate with `synform deploy secrets` for this scenario"
        )


def load_overlays(scn: Scenario, secrets_dir: Path) -> dict[str, dict[str, Any]]:
    """Every process's overlay (``emulator``, ``world``, ``monitor``, ``up``,
    ``agent/<robot>``) from ``secrets_dir``, checked against ``scn``."""
    out = {p: load_overlay(secrets_dir, p) for p in (ROUTER, *client_processes(scn))}
    check_router_overlay(scn, out[ROUTER], secrets_dir)
    return out


def secure_overlays(scn: Scenario, secrets_dir: Path) -> dict[str, dict[str, Any]]:
    """Fresh credentials in ``secrets_dir`` and every process's Zenoh config overlay,
    ready for :func:`merge_config`."""
    write_secrets(scn, secrets_dir)
    return load_overlays(scn, secrets_dir)


def overlay_user(overlay: Mapping[str, Any] | None) -> str | None:
    """The user a client overlay logs in as (None: no credentials)."""
    return (overlay or {}).get("transport", {}).get("auth", {}).get("usrpwd", {}).get("user")
