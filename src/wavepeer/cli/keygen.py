"""`wavepeer keygen --out peer.key`: write a new pre-shared session key (mode 0600)."""

from __future__ import annotations

from pathlib import Path

import click

from wavepeer.errors import KeyFileError
from wavepeer.security.keys import (
    DEFAULT_KEY_BYTES,
    KEY_MAX_BYTES,
    KEY_MIN_BYTES,
    key_fingerprint,
    write_key_file,
)


@click.command("keygen")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="key file to create (hex text, one line, mode 0600)")
@click.option("--bytes", "nbytes", type=click.IntRange(KEY_MIN_BYTES, KEY_MAX_BYTES),
              default=DEFAULT_KEY_BYTES, show_default=True, help="key length in bytes")
@click.option("--force", is_flag=True, help="replace an existing file")
def command(out: Path, nbytes: int, force: bool) -> None:
    """Create a random pre-shared key for authenticated sessions.

    Copy the same file to every peer of the session (over a channel you trust); peers
    started with it accept only datagrams carrying a valid MAC under it. The printed
    fingerprint names the key without revealing it.
    """
    from wavepeer.security.keys import generate_key

    try:
        key = write_key_file(out, generate_key(nbytes), force=force)
    except KeyFileError as err:
        raise click.BadParameter(err.message, param_hint="--out") from None
    click.echo(f"wrote {out} ({nbytes}-byte key, fingerprint {key_fingerprint(key)})")
