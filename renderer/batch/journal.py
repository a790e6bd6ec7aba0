"""The journal beside a batch's outputs: for each file written, the digest of what produced it,
so a rerun skips the jobs whose output exists and whose settings are unchanged."""
import json
import os

from ..io.atomic import write_json

NAME = ".gouraud-batch-journal.json"
FORMAT = 1


class Journal:
    """{output path relative to root: digest}, read at start, written atomically as jobs finish
    (merged with what is on disk then, so batches sharing a folder keep each other's entries)."""

    def __init__(self, root):
        self.root = root
        self.path = os.path.join(root, NAME)
        self.entries = self._read()
        self.changed = {}

    def _read(self):
        try:
            with open(self.path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, ValueError):
            return {}  # none yet, or unreadable: every job renders, the journal is rewritten
        entries = data.get("outputs") if isinstance(data, dict) else None
        return dict(entries) if isinstance(entries, dict) else {}

    def _key(self, output):
        return os.path.relpath(output, self.root)

    def is_current(self, output, digest):
        """True if output exists and the journal says `digest` produced it."""
        return self.entries.get(self._key(output)) == digest and os.path.isfile(output)

    def record(self, output, digest):
        self.entries[self._key(output)] = digest
        self.changed[self._key(output)] = digest

    def forget(self, output):
        self.entries.pop(self._key(output), None)
        self.changed[self._key(output)] = None

    def save(self):
        if not self.changed:
            return
        merged = self._read()
        for key, digest in self.changed.items():
            if digest is None:
                merged.pop(key, None)
            else:
                merged[key] = digest
        os.makedirs(self.root, exist_ok=True)
        write_json(self.path, {"format": FORMAT, "outputs": dict(sorted(merged.items()))})
        self.changed = {}
