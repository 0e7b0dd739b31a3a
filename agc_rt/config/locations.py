"""Where config files come from: the shipped ones (package data) and the site's own.

The shipped tree (``base.yaml``, ``scenarios/``, ``conditions/``, ``controller/``, ``site/``,
``bus/``) is ``configs/`` in the source tree and the package data ``agc_rt/shipped/`` of an
installed wheel (the same files: ``agc_rt/shipped`` is a link to ``configs/`` in the source
tree), read through :mod:`importlib.resources`, so an installed agc_rt runs from any directory.

A name (``--scenario step-10um``, ``layout: mill``, ``--controller pid``'s tuned overlay) is
looked up, first match wins, in

1. ``./configs/FOLDER/NAME.yaml`` under the working directory,
2. the site directory ``$AGC_CONFIG_DIR``, else systemd's ``$CONFIGURATION_DIRECTORY``
   (``ConfigurationDirectory=agc`` gives ``/etc/agc``), else ``/etc/agc``:
   ``SITE/FOLDER/NAME.yaml``,
3. the shipped tree.

A ``-c FILE`` that is not found as given is looked for in the site directory
(``-c agc.yaml`` is ``/etc/agc/agc.yaml``), then in the shipped tree (``-c
configs/site/stand1.yaml`` works from any directory). ``base.yaml`` is always the shipped one; a site
changes it with ``-c`` overlays. ``agc-run --check`` prints where each file came from.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Mapping

from agc_rt.errors import ConfigError

DEFAULT_SITE_DIR = Path("/etc/agc")


def shipped_dir() -> Path:
    """The shipped configuration tree (package data)."""
    return Path(str(resources.files("agc_rt").joinpath("shipped")))


def site_dir(env: Mapping[str, str] | None = None) -> Path:
    """``$AGC_CONFIG_DIR``, else ``$CONFIGURATION_DIRECTORY`` (its first entry), else /etc/agc."""
    env = os.environ if env is None else env
    if env.get("AGC_CONFIG_DIR"):
        return Path(env["AGC_CONFIG_DIR"])
    if env.get("CONFIGURATION_DIRECTORY"):
        return Path(env["CONFIGURATION_DIRECTORY"].split(":")[0])
    return DEFAULT_SITE_DIR


def search_path(env: Mapping[str, str] | None = None) -> list[tuple[str, Path]]:
    """``(origin, folder)`` in lookup order: working directory, site, shipped."""
    return [("working directory", Path.cwd() / "configs"), ("site", site_dir(env)),
            ("shipped", shipped_dir())]


def origin_of(path: Path, env: Mapping[str, str] | None = None) -> str:
    """"shipped", "site", "working directory" or "given" for a file found by this module."""
    resolved = path.resolve()
    for origin, folder in reversed(search_path(env)):
        try:
            resolved.relative_to(folder.resolve())
            return origin
        except (ValueError, OSError):
            continue
    return "given"


def find(folder: str, name: str, key: str, env: Mapping[str, str] | None = None) -> Path:
    """``FOLDER/NAME.yaml`` along the search path.

    :raises ConfigError: naming ``key``, with the names there are to choose from.
    """
    for _, root in search_path(env):
        candidate = root / folder / f"{name}.yaml"
        if candidate.is_file():
            return candidate
    known = sorted({f.stem for _, root in search_path(env) for f in (root / folder).glob("*.yaml")})
    raise ConfigError(f"{key}: unknown {key.rsplit('.', 1)[-1]} {name!r}; "
                      f"choose one of {known} or a path")


def config_file(name: Path | str, env: Mapping[str, str] | None = None) -> Path:
    """A ``-c`` file: as given, else (a relative name) in the site directory, else in the
    shipped tree (``-c configs/site/stand1.yaml`` or ``-c site/stand1.yaml`` from any directory
    of a wheel install: the README's and docs' commands work outside the source tree too).

    :raises ConfigError: found in none of them.
    """
    p = Path(name)
    if p.exists() or p.is_absolute():
        return p
    in_site = site_dir(env) / p
    if in_site.exists():
        return in_site
    parts = p.parts[1:] if p.parts[:1] == ("configs",) else p.parts
    shipped = shipped_dir().joinpath(*parts) if parts else None
    if shipped is not None and shipped.is_file():
        return shipped
    raise ConfigError(f"{p}: cannot read config file (no such file here, in {site_dir(env)} "
                      f"or among the shipped ones)")
