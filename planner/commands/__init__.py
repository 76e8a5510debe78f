"""One module per ``kickflip`` subcommand: ``add_parser(subparsers, name)`` and ``run(args)``."""
