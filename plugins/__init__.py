"""covplan's built-in plugins, one package per stage kind, registered through entry points."""
