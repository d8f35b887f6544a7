"""The command-line entry points: thin argument parsing over the packages below."""
