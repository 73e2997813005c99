"""A run folder, owned by one run at a time.

``RunFolder.claim(out, resume, force)`` creates the folder (or finds it) and
takes an exclusive OS lock (``fcntl.flock`` on ``out/.lock``) held for the
run's life: a second run into the same folder is refused while the first one
lives, and the lock goes with the process however it ends (kill -9 included).
A new run into a folder that already has contents is refused unless
``--force``, which clears it first, and only when the folder is a streamsim
run folder (it has ``run.json`` or ``scene.toml``): ``--force`` never deletes a
folder it did not write.
"""
from __future__ import annotations

import errno
import fcntl
import os
import shutil
from pathlib import Path

from streamsim.errors import SceneError

LOCK = ".lock"
MARKERS = ("run.json", "scene.toml")


def _create(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out}: is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError(f"--out {out}: cannot create the folder: "
                         f"{exc.strerror or exc}") from None


class RunFolder:
    def __init__(self, out: Path, fd: int):
        self.out, self._fd = out, fd

    @classmethod
    def claim(cls, out, resume: bool = False, force: bool = False) -> RunFolder:
        out = Path(out)
        if resume:
            if not out.is_dir():
                raise SceneError(f"{out}: no such run folder to resume")
        else:
            _create(out)
        try:
            fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise SceneError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise SceneError(f"{out}: another streamsim run is using this folder "
                                 "(its lock is held); wait for it or use another --out") from None
            raise SceneError(f"{out}: cannot lock the folder: {exc.strerror or exc}") from None
        folder = cls(out, fd)
        if not resume:
            try:
                folder._make_empty(force)
            except BaseException:
                folder.release()
                raise
        return folder

    def _make_empty(self, force: bool) -> None:
        contents = [p for p in self.out.iterdir() if p.name != LOCK]
        if not contents:
            return
        ours = any((self.out / m).exists() for m in MARKERS)
        if not force and ours:
            raise SceneError(f"--out {self.out}: holds an earlier run; --force clears it "
                             "first, --resume continues it")
        if not ours:
            raise SceneError(f"--out {self.out}: is not empty and not a streamsim run folder "
                             "(no run.json or scene.toml); choose another --out (--force "
                             "clears only run folders)")
        for p in contents:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)            # closing the descriptor drops the flock
            self._fd = None
