"""What ``auvftc run`` will open, checked before it opens anything: the signing key and its
timestamp file, the log directory (``link.connection`` is checked with the config itself).

``Service`` runs :func:`check_inputs` when it is built and ``auvftc run --check-config`` runs it
too, so the check says no to everything the service would refuse at start-up. Each problem
names the key and where its value came from (``file:line``, :func:`auvftc.config.locate`);
all of them together are a :class:`~auvftc.config.ConfigError` (exit 2).
"""

from __future__ import annotations

import os
from pathlib import Path

from auvftc.config import ConfigError, locate
from auvftc.schema import Config
from auvftc.service.io.signing import SigningError, TimestampStore, load_key, state_path


def log_dir_problem(directory: str) -> str | None:
    """Why the recorder could not write to ``directory`` (created if missing), or None."""
    probe = Path(directory).absolute()
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        return f"cannot write logs to {directory}: Not a directory"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"cannot write logs to {directory}: Permission denied"
    return None


def signing_problem(key_file: str, state_dir: str | None) -> str | None:
    """Why signing could not start (key missing, malformed or too open; its timestamp file
    unreadable, corrupt or in a directory the service cannot write), or None."""
    try:
        load_key(key_file)
        store = TimestampStore(state_path(key_file, state_dir))
        store.load()
    except SigningError as exc:
        return str(exc)
    where = store.path.parent
    if not where.is_dir() or not os.access(where, os.W_OK | os.X_OK):
        return f"signing state {store.path}: cannot write in {where} (link.signing_state_dir)"
    return None


def problems(cfg: Config) -> list[str]:
    """Every input problem, ``file:line: key: what``."""
    found = []
    lc = cfg.link
    if lc.signing_key_file:
        text = signing_problem(lc.signing_key_file, lc.signing_state_dir)
        if text:
            found.append(f"{locate(cfg, 'link.signing_key_file')}: link.signing_key_file: {text}")
    text = log_dir_problem(cfg.recorder.directory)
    if text:
        found.append(f"{locate(cfg, 'recorder.directory')}: recorder.directory: {text}")
    return found


def check_inputs(cfg: Config) -> None:
    """ConfigError listing :func:`problems` (nothing is opened, nothing written)."""
    found = problems(cfg)
    if found:
        raise ConfigError(found)
