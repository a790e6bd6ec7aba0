"""Write output files so that a failure never leaves a partial one: a temporary file in the
target folder, renamed into place when complete."""
import json
import os
import tempfile


def publish(tmp, path):
    """Rename a finished temporary file into place, with the permissions a plain open() would
    have given it (mkstemp makes files private to the user)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def write_json(path, data, allow_nan=True):
    """Write `data` as indented JSON to path, atomically."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=folder)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=2, allow_nan=allow_nan)
            fh.write("\n")
        publish(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
