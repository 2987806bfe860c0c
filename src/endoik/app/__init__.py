"""The command line, one thin module per command (registered in :mod:`endoik.app.cli`)."""
