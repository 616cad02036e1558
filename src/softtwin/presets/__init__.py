"""The gripper configs shipped with softtwin, one TOML file each.

:func:`softtwin.config.list_presets` names them and :func:`softtwin.config.load_config` reads
one by name (``load_config("paper")``); docs/model.md gives the source of every number.
"""

__all__: list[str] = []
