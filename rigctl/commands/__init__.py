"""One module per ``rigctl`` subcommand: ``add_parser(subparsers)`` and ``run(args)``."""
