"""Built-in robots plugins."""

from covplan import hookimpl


@hookimpl
def covplan_register(registry):
    pass
