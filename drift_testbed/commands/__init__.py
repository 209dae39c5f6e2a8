"""One module per `drift-testbed` subcommand; each defines register(subparsers)."""
