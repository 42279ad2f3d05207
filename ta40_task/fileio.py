"""Writing files so that a reader never sees half of one, and JSON that strict parsers accept."""

from __future__ import annotations

import enum
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml


def write_atomic(path: str | os.PathLike[str], write: Callable[[Path], object]) -> Path:
    """Write a file through a temporary sibling, then rename it into place.

    Args:
        path: The file to create or replace; its folder is created if needed.
        write: Writes the content to the path it is given (a temporary file with the same
            suffix, so that writers that go by the suffix, such as ``cv2.imwrite``, work).

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; a normal file is not
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def strict_json_value(obj: Any) -> Any:
    """A copy of ``obj`` that strict JSON can hold: non-finite floats become None, NumPy
    scalars and arrays become Python numbers and lists, tuples become lists.

    Args:
        obj: Nested dicts, lists, tuples, numbers, strings, booleans, None and NumPy values.

    Returns:
        The converted value; ``json.dumps(..., allow_nan=False)`` accepts it.

    Raises:
        TypeError: For a value JSON has no form for (named in the message).
    """
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): strict_json_value(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict_json_value(v) for v in obj]
    # NumPy without importing it here: scalars have item(), arrays tolist().
    if hasattr(obj, "tolist"):
        return strict_json_value(obj.tolist())
    if isinstance(obj, enum.Enum):
        return strict_json_value(obj.value)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def dumps_strict(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of ``strict_json_value(obj)`` with ``allow_nan=False``: never ``NaN`` or
    ``Infinity``, which are not JSON and which strict parsers reject."""
    return json.dumps(strict_json_value(obj), allow_nan=False, **kwargs)


def read_yaml_mapping(path: Path, error: type[Exception]) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping (an environment or a task file).

    Raises:
        error: One line naming the file and why: unreadable, not UTF-8 text, not valid YAML
            (with the line), or not a mapping at the top level.
    """
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file (not UTF-8 at byte {exc.start})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise error(f"{path}: not valid YAML{where}") from None
    if not isinstance(raw, dict):
        raise error(f"{path}: expected a mapping of fields at the top level")
    return raw
