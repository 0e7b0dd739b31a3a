"""The ``sink: mcap`` plugin: the ``log`` section, the file's name, and the registry factory.

:func:`build_sink` is what :mod:`agc_rt.registry` names; it builds the run's
:class:`~agc_rt.datalog.mcap_sink.McapSink` with the run's metadata
(:func:`~agc_rt.datalog.metadata.run_metadata`), the resolved config and the controller's diag keys.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from agc_rt.datalog.live import LiveViewError
from agc_rt.datalog.mcap_sink import McapSink, create_empty
from agc_rt.datalog.metadata import run_metadata
from agc_rt.datalog.options import LogConfig
from agc_rt.errors import ConfigError


def log_config(cfg: Any) -> LogConfig:
    """The ``log`` section as a :class:`LogConfig`. :raises ConfigError:"""
    from agc_rt.config import build

    return build(LogConfig, dict(cfg.log), "log")  # type: ignore[no-any-return]


def start_time_name(folder: Path, now: float | None = None) -> Path:
    """``folder/agc-YYYYmmdd-HHMMSS.mcap`` (local time), with -2, -3 ... if it exists."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(time.time() if now is None else now))
    path = folder / f"agc-{stamp}.mcap"
    n = 2
    while path.exists():
        path = folder / f"agc-{stamp}-{n}.mcap"
        n += 1
    return path


def reserve_name(folder: Path, now: float | None = None) -> Path:
    """A start-time name (:func:`start_time_name`) created empty and exclusively, so that two
    runs started in the same second, in two processes or on two stands sharing ``folder``,
    never get the same file: the loser of a race takes the next suffix."""
    folder.mkdir(parents=True, exist_ok=True)
    for _ in range(10000):
        path = start_time_name(folder, now)
        try:
            create_empty(path, exclusive=True)
            return path
        except FileExistsError:
            continue
    raise OSError(f"{folder}: no free log name for this second")


def diag_fields_of(cfg: Any) -> tuple[str, ...] | None:
    """The configured controller's ``diag_fields``; None for an unknown kind."""
    from agc_rt.config import controllers

    try:
        return controllers.diag_fields(cfg.kind("controller"), cfg.options("controller"))
    except Exception:  # an unknown kind is reported by the controller's own build
        return None


def build_sink(cfg: Any, path: Path | str | None = None) -> McapSink:
    """Registry factory (``sink: mcap``): the log of the run ``cfg`` describes.

    ``path`` (agc-run ``--log``) wins over ``log.path``; without either the file is named after
    the start time in ``log.dir``.

    :raises ConfigError: a bad ``log`` section, or the file cannot be created.
    """
    from agc_rt.config import yaml_dump

    opts = log_config(cfg)
    if opts.when_full == "auto":
        opts = dataclasses.replace(opts, when_full="wait" if cfg.loop.clock == "lockstep" else "drop")
    reserved = path is None and not opts.path
    try:
        if path is None:
            path = Path(opts.path) if opts.path else reserve_name(Path(opts.dir))
        return McapSink(path, opts, meta=run_metadata(cfg, opts.writer),
                        config_yaml=yaml_dump(cfg.tree), diag_fields=diag_fields_of(cfg),
                        reserved=reserved)
    except FileExistsError:
        raise ConfigError(f"log.path: {path} exists; a log is never overwritten (another name, "
                          f"or agc-run --overwrite)") from None
    except LiveViewError as err:
        raise ConfigError(str(err)) from None
    except OSError as err:
        where = path if path is not None else opts.dir
        raise ConfigError(f"log.path: cannot write the log {where}: "
                          f"{err.strerror or err}") from err
