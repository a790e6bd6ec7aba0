"""The `gouraud` command line (installed as the `gouraud_cli` package)."""
