"""``agc-opcua``: make the OPC UA server's certificates and the users' password hashes.

    agc-opcua certs /etc/agc/opcua --host mill-ctl-1      # server-cert.der, server-key.pem,
                                                          # client-cert.der, client-key.pem
    agc-opcua passwd                                      # prompts; prints the hash for
                                                          # opcua.users.<name>.password

Exit codes: 0 done, 2 usage, 3 the files cannot be written or asyncua is not installed,
4 internal error (a bug: one line, the traceback at --log-level debug).
"""

from __future__ import annotations

import asyncio
import os
import sys
from pathlib import Path

import click

from agc_rt import console
from agc_rt.daemon.opcua_link import hash_password

EXIT_FAILED = 3


async def make_certs(folder: Path, host: str, app_uri: str) -> list[Path]:
    from asyncua.crypto.cert_gen import setup_self_signed_certificate
    from cryptography.x509.oid import ExtendedKeyUsageOID

    folder.mkdir(parents=True, exist_ok=True)
    made = []
    umask = os.umask(0o077)  # the keys are never readable by others, not even for a moment
    try:
        for role, use, uri in (("server", ExtendedKeyUsageOID.SERVER_AUTH, app_uri),
                               ("client", ExtendedKeyUsageOID.CLIENT_AUTH, "urn:agc-rt:client")):
            key, cert = folder / f"{role}-key.pem", folder / f"{role}-cert.der"
            # RSA-2048, valid one year, the host in the subject alternative names
            await setup_self_signed_certificate(key, cert, uri, host, [use], {
                "organizationName": "agc_rt", "commonName": f"agc_rt {role}"})
            key.chmod(0o600)
            cert.chmod(0o644)  # a certificate is public
            made += [cert, key]
    finally:
        os.umask(umask)
    return made


#: what ``certs`` writes in its folder
CERT_FILES = ("server-cert.der", "server-key.pem", "client-cert.der", "client-key.pem")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@console.version_option("agc-opcua")
@console.log_level_option("agc-opcua")
def main() -> None:
    """Certificates and password hashes for agc-run's OPC UA server (docs/opcua.md)."""


def console_main() -> None:
    """The ``agc-opcua`` console script: the project's exit codes (an internal error is 4)."""
    console.main(main, "agc-opcua")


@main.command()
@click.argument("folder", type=click.Path(file_okay=False))
@click.option("--host", required=True, help="The host name or address clients connect to.")
@click.option("--app-uri", default="urn:agc-rt:server", show_default=True,
              help="Must equal opcua.application_uri.")
@click.option("--overwrite", is_flag=True,
              help="Replace certificates and keys already in FOLDER.")
def certs(folder: str, host: str, app_uri: str, overwrite: bool) -> None:
    """Self-signed server and client certificates (DER) and keys (PEM, mode 0600) in FOLDER."""
    there = [name for name in CERT_FILES if (Path(folder) / name).exists()]
    if there and not overwrite:
        # a new server key breaks every client that trusts the present certificate
        click.echo(f"agc-opcua: {Path(folder) / there[0]} exists: the HMIs and PLCs that trust "
                   f"the present certificate would have to trust the new one; --overwrite "
                   f"replaces them", err=True)
        sys.exit(EXIT_FAILED)
    try:
        made = asyncio.run(make_certs(Path(folder).resolve(), host, app_uri))
    except ImportError:
        click.echo("agc-opcua: needs asyncua (pip install 'agc_rt[plant]')", err=True)
        sys.exit(EXIT_FAILED)
    except OSError as err:
        click.echo(f"agc-opcua: cannot write {folder}: {err.strerror}", err=True)
        sys.exit(EXIT_FAILED)
    for path in made:
        click.echo(str(path))
    click.echo(f"set opcua.certificate: {made[0]} and opcua.private_key: {made[1]}")


@main.command()
@click.option("--stdin", "from_stdin", is_flag=True, help="Read the password from stdin.")
def passwd(from_stdin: bool) -> None:
    """Print the hash of a password for opcua.users.<name>.password."""
    if from_stdin:
        password = sys.stdin.readline().rstrip("\n")
    else:
        password = click.prompt("password", hide_input=True, confirmation_prompt=True)
    if not password:
        raise click.UsageError("empty password")
    click.echo(hash_password(password))


if __name__ == "__main__":
    main()
