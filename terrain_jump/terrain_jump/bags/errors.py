"""Error classes of the bags subpackage: each says which bag and what is wrong with it."""

from __future__ import annotations

from terrain_jump.errors import TerrainJumpError


class BagError(TerrainJumpError):
    """A bag that cannot be written, read or repaired."""


class BagNotFoundError(BagError, FileNotFoundError):
    """No bag at the path given (no directory, or no storage file in it)."""


class BagExistsError(BagError, FileExistsError):
    """A bag would be written into a path that exists already (never overwritten)."""


class BagWriteError(BagError, OSError):
    """The bag cannot be written: a read-only directory, a full disk, an I/O error."""


class BagCorruptError(BagError, ValueError):
    """The bag's files are not a readable rosbag2 bag (not MCAP, bad records)."""


class BagTruncatedError(BagCorruptError):
    """The bag was cut short (its recorder killed): no metadata.yaml or no MCAP footer.
    ``terrain-jump bag repair`` recovers its complete chunks."""


class MissingTopicError(BagError, KeyError):
    """A topic or message type the caller needs is not in the bag (a bag of another robot)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class UnknownTopicError(BagError, KeyError):
    """A message written to a topic the writer was not told about."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""
