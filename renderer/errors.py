"""The exception every user mistake becomes: the CLI prints it as one `error:` line."""


class UserError(Exception):
    """Bad input named by its file, key or value. Never a bug in the renderer."""
