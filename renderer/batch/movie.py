"""Turntable movies: an orbit's frames (read back from their files, wherever they were
rendered) as an animated GIF (Pillow, through imageio) or an MP4 (H.264, imageio-ffmpeg's ffmpeg)."""
import os
import string

from ..errors import UserError
from ..io.atomic import replacing, write_bytes

MOVIE_FIELDS = ("stem", "shading", "width", "height")
FORMATS = (".gif", ".mp4")
FRAME_FORMATS = (".png", ".jpg", ".jpeg")
EXTRA = "pip install 'gouraud-highlight[movie]'"


def check_movie(path):
    """Raise UserError unless a movie can be written to `path` (a template of MOVIE_FIELDS)."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise UserError(f"--movie {path}: give a .gif or .mp4 file")
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(path) if f is not None]
    except ValueError as exc:
        raise UserError(f"--movie {path}: not a valid template ({exc})") from None
    for field in fields:
        if field.split(".")[0].split("[")[0] not in MOVIE_FIELDS:
            raise UserError(f"--movie {path}: unknown field {{{field}}}; fields: "
                            + ", ".join("{%s}" % f for f in MOVIE_FIELDS))
    try:
        import imageio  # noqa: F401
        if ext == ".mp4":
            import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise UserError(f"--movie needs imageio (and imageio-ffmpeg for MP4): {EXTRA}") from None


def plan_movies(template, jobs):
    """{movie path: [Job] in frame order}: one movie per orbit (input stem, shading, size).
    UserError, before anything renders, if two orbits would share a file."""
    groups = {}
    for job in jobs:
        if job.frames:
            key = (job.stem, job.scene.render.shading, job.scene.width, job.scene.height)
            groups.setdefault(key, []).append(job)
    plan, owner = {}, {}
    for key, members in groups.items():
        path = os.path.abspath(template.format(**dict(zip(MOVIE_FIELDS, key))))
        if path in owner:
            raise UserError(f"--movie {template}: the orbits of {owner[path]} and {key[:2]} "
                            f"would share {path}; add {{stem}} and {{shading}} to it")
        owner[path] = key[:2]
        plan[path] = sorted(members, key=lambda j: j.frame)
    return plan


def write_movies(plan, records, fps):
    """[{path, frames, status, error}] for plan_movies' movies: each written when every frame of
    it is done or skipped."""
    movies = []
    for path, frames in plan.items():
        entry = dict(path=path, frames=len(frames), status="done", error=None)
        bad = [j for j in frames if records[j.index]["status"] not in ("done", "skipped")]
        if bad:
            entry.update(status="failed", error=f"{path}: not written: {len(bad)} of its "
                                                f"{len(frames)} frames failed")
        elif os.path.splitext(frames[0].output)[1].lower() not in FRAME_FORMATS:
            entry.update(status="failed", error=f"{path}: not written: movies are made of "
                                                ".png or .jpg frames")
        else:
            try:
                write_movie(path, [j.output for j in frames], fps)
            except UserError as exc:
                entry.update(status="failed", error=str(exc))
        movies.append(entry)
    return movies


def write_movie(path, frame_paths, fps):
    """Write the images frame_paths (8-bit RGB, one size) as a looping GIF or an MP4, atomically."""
    import imageio.v3 as iio
    import numpy as np

    frames = [np.asarray(iio.imread(p))[..., :3] for p in frame_paths]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if path.lower().endswith(".gif"):
        data = iio.imwrite("<bytes>", np.stack(frames), extension=".gif",
                           duration=1000.0 / fps, loop=0)
        write_bytes(path, data)
        return
    import imageio_ffmpeg

    h, w = frames[0].shape[:2]
    with replacing(path) as tmp:
        # yuv420p (what players expect) needs even sizes: pad by a row or column, not rescale.
        writer = imageio_ffmpeg.write_frames(
            tmp.name, (w + w % 2, h + h % 2), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            macro_block_size=1, quality=8)
        writer.send(None)
        for frame in frames:
            writer.send(np.ascontiguousarray(np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)),
                                                    mode="edge")))
        writer.close()
