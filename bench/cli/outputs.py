"""Output paths of the commands: checked up front, written last and together.

Two rules of the command line (README "Command line"):

- **An output never replaces an input, nor another output.** Every output
  path is compared with every input and every other output by its resolved
  path (symlinks followed) and, when both exist, by device and inode (hard
  links), before any work is done.
- **On a failure no output is left.** Output locations are checked before
  any work (the option is named, not a temporary file); the files are
  computed in memory (figures in a private temporary folder) and written
  only at the end, together (:func:`calib.io.atomic.atomic_write_group`);
  a folder the command created is removed again if anything fails.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
from collections.abc import Iterator, Mapping
from pathlib import Path

from calib.errors import CalibInputError
from calib.io.atomic import atomic_write_group

__all__ = ["Staged", "check_folder", "check_outputs", "created_folder"]

_Path = str | os.PathLike


def _same(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links
    except OSError:
        return False


def _existing_ancestor(path: Path) -> Path:
    p = Path(os.path.abspath(path)).parent
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_location(option: str, path: Path, *, folder_may_be_created: bool) -> None:
    shown = f"{option} {str(path)!r}"
    if path.is_dir():
        raise CalibInputError(f"{shown}: is a folder; expected a file name")
    if path.is_symlink() and not path.exists():
        raise CalibInputError(f"{shown}: is a dangling symbolic link")
    if path.exists() and not stat.S_ISREG(path.stat().st_mode):
        raise CalibInputError(f"{shown}: is not a regular file")
    parent = Path(os.path.abspath(path)).parent
    if not parent.exists() and folder_may_be_created:
        parent = _existing_ancestor(path)
    if not parent.is_dir():
        what = "does not exist" if not parent.exists() else "is not a folder"
        raise CalibInputError(f"{shown}: its folder {str(parent)!r} {what}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CalibInputError(f"{shown}: its folder {str(parent)!r} is not writable")


def check_outputs(
    inputs: Mapping[str, _Path | None],
    outputs: Mapping[str, _Path | None],
    folders: Mapping[str, tuple[_Path | None, tuple[str, ...]]] | None = None,
) -> None:
    """Refuse unusable output paths and outputs that would replace an input or each other.

    Parameters
    ----------
    inputs : dict of str to path or None
        What each input is called in messages (``"MODEL"``, ``"--holdout"``)
        -> its path; None entries are ignored.
    outputs : dict of str to path or None
        Option (``"--out"``) -> output file; None entries are ignored.
    folders : dict of str to (path or None, tuple of str), optional
        Option (``"--plots"``) -> (folder, names of the files written into
        it); the folder may not exist yet (it is created at the end), but
        it must not be an existing file.

    Raises
    ------
    CalibInputError
        One line naming the option and the path: an empty name, a folder
        given as a file, a missing or read-only folder, a file given as a
        folder, or the same file as an input or another output.
    """
    files: list[tuple[str, Path]] = []
    for option, p in outputs.items():
        if p is None:
            continue
        if not str(p).strip():
            raise CalibInputError(f"{option}: expected a file name, got ''")
        _check_location(option, Path(p), folder_may_be_created=False)
        files.append((option, Path(p)))
    for option, (folder, names) in (folders or {}).items():
        if folder is None:
            continue
        d = Path(folder)
        if not str(folder).strip():
            raise CalibInputError(f"{option}: expected a folder name, got ''")
        if d.exists() and not d.is_dir():
            raise CalibInputError(f"{option} {str(d)!r}: is a file; expected a folder")
        for name in names:
            _check_location(option, d / name, folder_may_be_created=True)
            files.append((option, d / name))
    for i, (option, p) in enumerate(files):
        for what, q in inputs.items():
            if q is not None and _same(p, Path(q)):
                raise CalibInputError(
                    f"{option} {str(p)!r} is the input {what} {str(q)!r}; "
                    "refusing to overwrite an input"
                )
        for other, q in files[:i]:
            if _same(p, q):
                raise CalibInputError(f"{option} {str(p)!r} is the same file as {other} {str(q)!r}")


def check_folder(option: str, folder: _Path, inputs: Mapping[str, _Path | None] = {}) -> None:
    """Refuse an output folder that is empty text, an existing file or not creatable.

    Parameters
    ----------
    option : str
        The option named in messages (``"--out"``).
    folder : path
        The output folder; it may exist (files in it are replaced) or not
        (it is created, with missing parents).
    inputs : dict of str to path or None, optional
        Inputs that must not be this folder.

    Raises
    ------
    CalibInputError
    """
    d = Path(folder)
    if not str(folder).strip():
        raise CalibInputError(f"{option}: expected a folder name, got ''")
    if d.exists() and not d.is_dir():
        raise CalibInputError(f"{option} {str(d)!r}: is a file; expected a folder")
    base = d if d.is_dir() else _existing_ancestor(d)
    if not base.is_dir():
        raise CalibInputError(f"{option} {str(d)!r}: {str(base)!r} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise CalibInputError(f"{option} {str(d)!r}: {str(base)!r} is not writable")
    for what, q in inputs.items():
        if q is not None and _same(d, Path(q)):
            raise CalibInputError(f"{option} {str(d)!r} is the input {what}")


@contextlib.contextmanager
def created_folder(folder: _Path) -> Iterator[Path]:
    """Create ``folder`` (with parents) for the block; remove what was created if it fails.

    Folders that existed before are left alone, whatever happens; the ones
    this call created are removed with their content when the block raises,
    so a failed command leaves no empty (or half-filled) output folder.

    Parameters
    ----------
    folder : path
        The output folder.

    Yields
    ------
    Path
        ``folder``.
    """
    d = Path(folder)
    first_new = None
    p = Path(os.path.abspath(d))
    while not p.exists():
        first_new = p
        p = p.parent
    d.mkdir(parents=True, exist_ok=True)
    try:
        yield d
    except BaseException:
        if first_new is not None:
            shutil.rmtree(first_new, ignore_errors=True)
        raise


class Staged:
    """Output files kept in memory until :meth:`commit` writes them all.

    Examples
    --------
    >>> out = Staged()
    >>> out.add("result.json", b"{}")  # doctest: +SKIP
    >>> out.commit()  # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._files: list[tuple[Path, bytes]] = []

    def add(self, path: _Path, data: bytes | str) -> None:
        """Keep ``data`` (text is UTF-8 encoded) for ``path``."""
        self._files.append((Path(path), data.encode("utf-8") if isinstance(data, str) else data))

    def add_file(self, path: _Path, source: _Path) -> None:
        """Keep the bytes of the file ``source`` (e.g. a rendered figure) for ``path``."""
        self.add(path, Path(source).read_bytes())

    def commit(self) -> None:
        """Write every file (:func:`calib.io.atomic.atomic_write_group`), creating folders.

        If writing fails, no target has been touched and the folders created
        here are removed again.

        Raises
        ------
        CalibInputError
            Naming the target that could not be written (not its temporary file).
        """
        created: list[Path] = []
        try:
            for path, _ in self._files:
                p = Path(os.path.abspath(path)).parent
                new = []
                while not p.exists():
                    new.append(p)
                    p = p.parent
                created.extend(reversed(new))
                path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_group(self._files)
        except OSError as e:
            for d in created:
                shutil.rmtree(d, ignore_errors=True)
            raise CalibInputError(f"cannot write {e.filename}: {e.strerror or e}") from None
        except BaseException:
            for d in created:
                shutil.rmtree(d, ignore_errors=True)
            raise
