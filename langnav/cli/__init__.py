"""Command-line interface: thin argument parsing over library calls."""
