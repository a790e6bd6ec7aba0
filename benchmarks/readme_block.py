"""Write a benchmark script's own figures block into benchmarks/README.md, between markers, so
the figures there always come from a script run (date, machine, commit, duration) with a line
per target saying whether it is met.

    write_figures_block("bench_shading", context, targets, body)

replaces everything between `<!-- figures:bench_shading begin -->` and
`<!-- figures:bench_shading end -->` (appending the block at the end of the file the first
time). context: bench_split.run_context()'s dict (date, command, commit, dirty, machine,
threads, load_average_before), optionally with "duration_s"; targets: [(description,
met: True / False / None (not measured), detail)]; body: Markdown written below the targets.
"""
import os
import re

from gouraud.io.atomic import write_text

README = os.path.join(os.path.dirname(os.path.abspath(__file__)), "README.md")
VERDICT = {True: "met", False: "missed", None: "not measured"}


def markers(name):
    return (f"<!-- figures:{name} begin (written by the script; edits here are replaced) -->",
            f"<!-- figures:{name} end -->")


def context_line(ctx):
    m = ctx["machine"]
    commit = "unknown" if ctx.get("commit") is None else ctx["commit"][:10] + (
        " (with uncommitted changes)" if ctx.get("dirty") else "")
    took = f"; took {ctx['duration_s']:.0f} s" if ctx.get("duration_s") is not None else ""
    return (f"Run {ctx['date']}, commit {commit}: `{ctx['command']}` on {m['cpu']}, "
            f"{m['cores']} cores, {m['platform']}, Python {m['python']}, Numba {m['numba']}; "
            f"{ctx.get('threads')} threads; load average before {ctx.get('load_average_before')}"
            f"{took}.")


def block_text(name, ctx, targets, body=""):
    begin, end = markers(name)
    lines = [begin, "", context_line(ctx), ""]
    if targets:
        lines.append("Targets (the project's goals; a missed one is open work, not a broken run):")
        lines.append("")
        for description, met, detail in targets:
            lines.append(f"- **{VERDICT[met]}**: {description}" + (f" ({detail})" if detail else ""))
        lines.append("")
    if body.strip():
        lines += [body.strip(), ""]
    lines.append(end)
    return "\n".join(lines)


def write_figures_block(name, ctx, targets, body="", readme=README):
    """Replace (or append) the block `name` in readme, atomically. Returns the block's text."""
    begin, end = markers(name)
    text = open(readme, encoding="utf-8").read() if os.path.exists(readme) else ""
    block = block_text(name, ctx, targets, body)
    pattern = re.compile(re.escape(begin.split(" (")[0]) + r".*?" + re.escape(end), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    write_text(readme, text)
    return block
