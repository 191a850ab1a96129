"""Hardware plugins found by name through the ``terrain_jump.hardware`` entry-point group.

A lab's driver package registers its plugin class in its own ``pyproject.toml``::

    [project.entry-points."terrain_jump.hardware"]
    my_drive = "my_lab_drivers.drive:MyDrive"

and, once installed in the same environment, ``my_drive`` is a plugin name the
executor takes, with nothing changed in this repository.
"""

from __future__ import annotations

from importlib import metadata

from terrain_jump.hardware.interface import HardwareError, HardwarePlugin

ENTRY_POINT_GROUP = "terrain_jump.hardware"


class UnknownPluginError(HardwareError, LookupError):
    """A plugin name that no installed distribution registers (the message lists those that do)."""


class PluginLoadError(HardwareError):
    """A registered plugin that cannot be loaded: its module fails to import, or the name
    it points at is not a :class:`HardwarePlugin` subclass."""


def _entry_points() -> dict[str, metadata.EntryPoint]:
    """The group's entry points by name (the first of a name wins, as importlib orders them)."""
    found: dict[str, metadata.EntryPoint] = {}
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(entry.name, entry)
    return found


def installed_plugins() -> dict[str, str]:
    """Every installed plugin: name -> ``"module:attr"``, sorted by name."""
    return {name: entry.value for name, entry in sorted(_entry_points().items())}


def describe_installed() -> str:
    """The installed plugin names in words, for messages."""
    names = list(installed_plugins())
    return ", ".join(names) if names else "none"


def load_plugin_class(name: str) -> type[HardwarePlugin]:
    """The plugin class registered as ``name``.

    Raises :class:`UnknownPluginError` (listing the installed names) when no
    distribution registers it, :class:`PluginLoadError` when it cannot be loaded.
    """
    entry = _entry_points().get(name)
    if entry is None:
        raise UnknownPluginError(
            f"no hardware plugin named {name!r}; installed plugins "
            f"({ENTRY_POINT_GROUP} entry points): {describe_installed()}")
    try:
        loaded = entry.load()
    except Exception as exc:  # any error of a third-party module's import is its own fault
        raise PluginLoadError(
            f"hardware plugin {name!r} ({entry.value}) cannot be loaded: "
            f"{type(exc).__name__}: {exc}") from exc
    if not (isinstance(loaded, type) and issubclass(loaded, HardwarePlugin)):
        raise PluginLoadError(
            f"hardware plugin {name!r} ({entry.value}) is {loaded!r}, not a subclass of "
            f"terrain_jump.hardware.interface.HardwarePlugin")
    return loaded
