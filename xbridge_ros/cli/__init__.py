"""The ``xbridge`` command line: one module per subcommand."""
