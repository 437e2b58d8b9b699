"""cli: the ``meshwright`` command (typer). No logic of its own: it calls the library."""
