"""The exception every user mistake becomes: the CLI prints it as one `error:` line."""


class UserError(Exception):
    """Bad input named by its file, key or value. Never a bug in the renderer."""


class SettingError(UserError):
    """A bad setting given on the command line (`--set KEY=VALUE` or a scene flag), named by its
    key: a usage error, so the command exits 2 (a bad scene file's own key exits 1)."""
