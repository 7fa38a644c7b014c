"""One module per ``gcs`` subcommand, each with ``add_parser(subparsers)``."""
