"""A complete minimal terrain_jump hardware plugin: :class:`MinimalDrive` (``minimal_example``)."""

from minimal_drive_plugin.drive import MinimalDrive

__all__ = ["MinimalDrive"]
