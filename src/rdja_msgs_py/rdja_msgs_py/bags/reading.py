"""Reading rosbag2 bags with rosbags: a bag directory or a bare ``.mcap``/``.db3`` file.

Every problem with a bag (missing, truncated, unknown or wrong message types, unreadable bytes) raises
:class:`BagError` with one sentence that names the bag and what is wrong.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader

__all__ = ["BagError", "custom_data", "describe_error", "open_bag", "raw_messages"]


class BagError(Exception):
    """A bag that cannot be read as asked; the message is one sentence for the user."""


def describe_error(exc: BaseException) -> str:
    text = str(exc).strip().rstrip(".")
    return text or type(exc).__name__


@contextmanager
def open_bag(path: str | Path) -> Iterator[Reader]:
    """An open rosbags Reader of a bag directory or a bare ``.mcap``/``.db3`` file."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        hint = (f": a recording that was never closed? rdja-bag reindex {p} rebuilds it"
                if any(p.glob("*.mcap")) else "")
        raise BagError(f"{p}: not a rosbag2 bag (no metadata.yaml{hint})")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, OSError, KeyError ... on bad bags
        raise BagError(f"{p}: cannot open the bag: {describe_error(exc)}") from None
    try:
        yield reader
    finally:
        reader.close()


def raw_messages(reader: Reader, connections: Sequence[Connection], source: str,
                 start: int | None = None, stop: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
    """(connection, receive time ns, CDR bytes) in time order, read errors as :class:`BagError`."""
    if not connections:
        return
    try:
        yield from reader.messages(connections, start=start, stop=stop)
    except BagError:
        raise
    except Exception as exc:  # truncated or corrupt storage
        raise BagError(f"{source}: the bag is damaged: {describe_error(exc)}") from None


def custom_data(reader: Reader) -> dict[str, str]:
    """The ``custom_data`` of an open bag's metadata (empty for a bare storage file)."""
    metadata = getattr(reader.storage, "metadata", None)
    custom = getattr(metadata, "custom", None)
    return dict(custom) if isinstance(custom, Mapping) else {}
