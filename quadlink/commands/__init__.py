"""One module per quadlink subcommand (see quadlink/cli.py)."""
