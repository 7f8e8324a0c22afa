"""Built-in controller plugins."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    pass
