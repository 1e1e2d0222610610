"""The ``farm-stereo`` command: one module per subcommand."""
