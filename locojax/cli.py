"""The ``locojax`` command line: identify, synthesize, evaluate, demo.

One error boundary (`_Group.main`) turns every error a user can cause (``ValueError``,
``OSError``, click usage errors, any exception defined in locojax) into one line on
stderr, ``locojax: error: ...``, and exit status 1 (2 for usage errors). Anything else is
a bug: one line saying so, exit status 3. ``LOCOJAX_DEBUG=1`` re-raises everything with
its traceback. Outputs are written atomically (`locojax._atomic`), so a failed command
leaves no partial file. Progress bars (tqdm) go to stderr and only on a terminal.
"""

import contextlib
import errno
import json
import math
import os
import pathlib
import sys
import tempfile
import time
import warnings

import click

from . import locomotion as loco
from ._atomic import atomic_path
from .datasets import CMU_ACKNOWLEDGEMENT, cmu_data_dir, subject_16
from .locomotion import DEFAULT_PRESET, PRESETS

DEFAULT_PATH_SPEC = "line 3; arc 1.5 90; line 2"


# --------------------------------------------------------------------------- error boundary


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "(no message)"


def _describe(err: BaseException) -> str:
    if isinstance(err, OSError) and err.filename is not None:
        what = err.strerror or str(err)
        return _one_line(f"{what}: {err.filename}")
    text = str(err)
    try:
        import equinox as eqx

        if isinstance(err, eqx.EquinoxRuntimeError):
            # Its message carries a long explanation after the first line.
            text = next((ln for ln in text.splitlines() if ln.strip()), text)
    except (ImportError, AttributeError):
        pass
    return _one_line(text) if text.strip() else type(err).__name__


def _is_user_error(err: BaseException) -> bool:
    if isinstance(err, (ValueError, OSError)):
        return True
    module = type(err).__module__ or ""
    if module == "locojax" or module.startswith("locojax."):
        return True
    try:
        import equinox as eqx

        return isinstance(err, eqx.EquinoxRuntimeError)
    except (ImportError, AttributeError):
        return False


def _debug() -> bool:
    return os.environ.get("LOCOJAX_DEBUG", "") not in ("", "0", "false", "no")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"locojax: warning: {_one_line(str(message))}", err=True)


def _fail(message: str, code: int) -> int:
    click.echo(f"locojax: error: {message}", err=True)
    return code


class _Group(click.Group):
    """A click group whose ``main`` is the single error boundary of the command line."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning  # one line each, like the errors
            return self._main(args, prog_name, complete_var, standalone_mode, **extra)

    def _main(self, args, prog_name, complete_var, standalone_mode, **extra):
        try:
            rv = super().main(
                args, prog_name or "locojax", complete_var, standalone_mode=False, **extra
            )
            code = rv if isinstance(rv, int) else 0
        except click.exceptions.NoArgsIsHelpError as err:
            click.echo(err.ctx.get_help() if err.ctx else str(err), err=True)
            code = err.exit_code
        except click.ClickException as err:
            message = _one_line(err.format_message())
            ctx = getattr(err, "ctx", None)
            if isinstance(err, click.UsageError) and ctx is not None:
                message += f" (see '{ctx.command_path} --help')"
            code = _fail(message, err.exit_code)
        except click.Abort:
            code = _fail("aborted", 1)
        except KeyboardInterrupt:
            if _debug():
                raise
            code = _fail("interrupted", 130)
        except Exception as err:  # the boundary: everything becomes one line
            if _debug():
                raise
            if _is_user_error(err):
                code = _fail(_describe(err), 1)
            else:
                code = _fail(
                    f"internal error, please report it: {type(err).__name__}: {_describe(err)} "
                    "(rerun with LOCOJAX_DEBUG=1 for the traceback)",
                    3,
                )
        if standalone_mode:
            sys.exit(code)
        return code


# --------------------------------------------------------------------------- helpers


class _Progress:
    """``progress(message, fraction)`` callback drawing one tqdm bar on stderr.

    A background thread redraws the bar (its elapsed time) twice a second, so a stage
    that compiles or computes for a while still shows that the command is working.
    Usable as a context manager (closes on exit).
    """

    def __init__(self, description: str, message: str = ""):
        import threading

        from tqdm.auto import tqdm

        # disable=None: draw only when stderr is a terminal (not in pipes, logs, tests).
        self.bar = tqdm(total=1000, desc=description, file=sys.stderr, disable=None, leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}")
        self.description = description
        self._stop = threading.Event()
        self._ticker = None
        if not self.bar.disable:
            self._ticker = threading.Thread(target=self._tick, daemon=True)
            self._ticker.start()
        if message:
            self(message)

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            self.bar.refresh()

    def __call__(self, message: str = "", fraction: float | None = None) -> None:
        if message:
            self.bar.set_description_str(f"{self.description}: {message}", refresh=False)
        if fraction is not None and math.isfinite(fraction):
            self.bar.n = int(round(1000 * min(max(fraction, 0.0), 1.0)))
        self.bar.refresh()

    def close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        self.bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _existing_file(path: str, what: str) -> pathlib.Path:
    p = pathlib.Path(path)
    if not p.exists():
        raise FileNotFoundError(errno.ENOENT, f"{what} not found", str(p))
    if not p.is_file():
        raise IsADirectoryError(errno.EISDIR, f"{what} is not a file", str(p))
    return p


def _check_output(path: str, what: str, suffix: str | None = None) -> pathlib.Path:
    """Fail before any long work if ``path`` cannot be written (or, with ``suffix``, does
    not end in it): a probe file is created and removed in its directory, which also
    catches permissions, read-only file systems and full inode tables."""
    p = pathlib.Path(path)
    if suffix is not None and p.suffix.lower() != suffix:
        raise ValueError(f"the {what} {path!r} must end in {suffix} (it is written as {suffix[1:].upper()} data)")
    parent = p.parent if str(p.parent) else pathlib.Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(errno.ENOENT, f"cannot write the {what}: its directory does not exist", str(parent))
    if p.is_dir():
        raise IsADirectoryError(errno.EISDIR, f"the {what} path is a directory", str(p))
    if p.exists() and not os.access(p, os.W_OK):
        raise PermissionError(errno.EACCES, f"cannot write the {what}: permission denied", str(p))
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{p.name}.", suffix=".probe")
    except OSError as err:
        raise type(err)(err.errno, f"cannot write the {what}: {err.strerror or err}", str(p)) from None
    os.close(fd)
    os.unlink(probe)
    return p


def _short(text: str, limit: int = 80) -> str:
    """``text`` on one line, cut to ``limit`` characters (a path spec can be any length)."""
    text = _one_line(text)
    return text if len(text) <= limit else text[: limit - 25] + f"... ({len(text)} characters)"


def _find_asf(amc: pathlib.Path) -> pathlib.Path:
    found = sorted(amc.parent.glob("*.asf"))
    if len(found) == 1:
        return found[0]
    raise ValueError(
        f"{amc}: AMC trials need their skeleton; pass --asf SKELETON.asf"
        + (f" (found {len(found)} .asf files beside it)" if found else "")
    )


def load_trials(files, asf: str | None = None, *, fps: float = 120.0, show_progress: bool = True) -> list:
    """Read walking trials from BVH files, or AMC files with their ASF skeleton.

    ``asf`` applies to every ``.amc`` file; without it, the single ``.asf`` file beside
    an AMC file is used. AMC files carry no frame rate: ``fps`` (CMU: 120 Hz) is used.
    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` (``MocapFormatError``)
    for an unknown suffix or a malformed file.
    """
    from .io import read_amc, read_bvh

    if not files:
        raise ValueError("no trial files given; pass one or more .bvh or .amc files")
    paths = [_existing_file(f, "trial file") for f in files]
    asf_path = _existing_file(asf, "ASF skeleton file") if asf else None
    for p in paths:
        if p.suffix.lower() not in (".bvh", ".amc"):
            raise ValueError(f"{p}: unknown trial format {p.suffix!r}; give .bvh or .amc files")
    from tqdm.auto import tqdm

    motions = []
    for p in tqdm(paths, desc="reading trials", file=sys.stderr, disable=None if show_progress else True, leave=False):
        if p.suffix.lower() == ".bvh":
            motions.append(read_bvh(p))
        else:
            motions.append(read_amc(p, asf_path or _find_asf(p), frame_rate=fps))
    return motions


def _load_model(path: str | None):
    if path is None:
        return loco.load_pretrained()
    p = _existing_file(path, "model file")
    return loco.LocomotionModel.load(p)


def _jsonable(value):
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy / jax arrays and scalars
        return _jsonable(np.asarray(value).tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _undefined(value, key="") -> list[str]:
    """Keys of ``value`` (nested dicts and lists) holding NaN or inf."""
    if isinstance(value, dict):
        return [k for name, v in value.items() for k in _undefined(v, f"{key}.{name}" if key else str(name))]
    if isinstance(value, (list, tuple)):
        return [k for i, v in enumerate(value) for k in _undefined(v, f"{key}[{i}]")]
    if isinstance(value, float) and not math.isfinite(value):
        return [key]
    return []


def _check_metrics(result: dict) -> None:
    """Refuse to report NaN metrics as a success (exit 0): name them instead."""
    bad = [k for k in _undefined(_to_float(result)) if not k.startswith("spectral_radius")]
    if bad:
        raise ValueError(
            f"evaluation gave undefined (NaN or infinite) metrics: {', '.join(bad[:6])}"
            + (f" and {len(bad) - 6} more" if len(bad) > 6 else "")
            + "; the trials or the model carry no usable motion (a model identified from motionless trials?)"
        )


def _to_float(value):
    import numpy as np

    if isinstance(value, dict):
        return {k: _to_float(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_float(v) for v in value]
    if hasattr(value, "tolist"):
        return _to_float(np.asarray(value).tolist())
    return value


# Rows of the synthesis table: (key in evaluate's "synthesis" dict, label, unit, scale).
_SYNTHESIS_ROWS = (
    ("speed", "speed", "m/s", 1.0),
    ("cadence", "cadence", "steps/min", 1.0),
    ("stride_length", "stride length", "m", 1.0),
    ("bob", "pelvis bob (std)", "mm", 1000.0),
    ("bob_about_floor", "  about the floor plane", "mm", 1000.0),
    ("sway", "lateral sway (std)", "mm", 1000.0),
    ("lean_into_turns", "lean into turns", "deg", 1.0),
    ("foot_skate", "foot skate (project)", "%", 100.0),
    ("skate_gmd", "foot skate (GMD ratio)", "%", 100.0),
    ("foot_skate_cleaned", "  after clean-up", "%", 100.0),
    ("skate_gmd_cleaned", "  GMD after clean-up", "%", 100.0),
)


def _print_synthesis(gait: dict) -> None:
    """Evaluate's synthesis figures as a table: synthesised on the main path vs recorded."""
    click.echo("  synthesis on each trial's main path (artificial path), mean over trials:")
    click.echo(f"    {'measure':24s} {'unit':>9s} {'synthesised':>12s} {'recorded':>10s}")
    for key, label, unit, scale in _SYNTHESIS_ROWS:
        if key not in gait:
            continue
        cells = [gait.get(k) for k in (key, key + "_recorded")]
        text = ["n/a" if v is None else f"{v * scale:.3g}" for v in cells]
        click.echo(f"    {label:24s} {unit:>9s} {text[0]:>12s} {text[1]:>10s}")


def _print_metrics(result: dict) -> None:
    for key, value in result.items():
        if key == "synthesis" and isinstance(value, dict):
            _print_synthesis(value)
        elif key == "trials" and isinstance(value, list):
            # per-trial synthesis figures are in --json; the table above is their mean
            trimmed = [{k: v for k, v in row.items() if k != "synthesis"} for row in value]
            click.echo(f"  {key}: {_fmt(trimmed)}")
        elif isinstance(value, dict):
            inner = ", ".join(f"{k} {_fmt(v)}" for k, v in value.items())
            click.echo(f"  {key}: {inner}")
        else:
            click.echo(f"  {key}: {_fmt(value)}")


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _model_height_speed(model, speed: float | None) -> tuple[float, float]:
    from .locomotion._paths import DEFAULT_HEIGHT, DEFAULT_SPEED

    # The model knows its character: mean pelvis height and training walking speed.
    height = float(getattr(model, "pelvis_height", DEFAULT_HEIGHT))
    if speed is None:
        speed = float(getattr(model, "walking_speed", DEFAULT_SPEED))
    return height, speed


def _synthesize_to_files(
    model, spec: str, speed, fps: float, out: str, gif: str | None, html: str | None = None, cleanup=True, seed=0
) -> dict:
    """``cleanup``: True, False or a `FootplantOptions`, and ``seed``, as `synthesize` takes them."""
    from .io import write_bvh
    from .locomotion import parse_path_spec, path_from_segments
    from .locomotion._limits import check_segments_size

    segments = parse_path_spec(spec)
    height, speed = _model_height_speed(model, speed)
    # frames = length / speed x fps at the model's rate and at the output rate, before any work
    check_segments_size(segments, speed, max(float(fps), float(model.fps)))
    # the model steps at its own rate; the output is resampled to --fps afterwards
    path = path_from_segments(segments, speed=speed, fps=model.fps, height=height)
    with _Progress("synthesize", "walking the path") as progress:
        motion = loco.synthesize(model, path, fps=fps, cleanup=cleanup, seed=seed)
        progress("writing BVH", 0.5 if gif else 0.9)
        with atomic_path(out) as tmp_bvh, _viewer_beside(html, [motion], ["synthesised"], paths=[path]):
            write_bvh(tmp_bvh, motion)
            if gif is not None:
                progress("drawing the GIF", 0.6)
                from .plotting import animate_motion

                with atomic_path(gif) as tmp_gif:
                    animate_motion(motion, path=path, out=tmp_gif)
    return {"frames": int(motion.n_frames), "seconds": motion.n_frames / fps, "speed": speed}


def _enable_compilation_cache() -> None:
    """JAX's persistent compilation cache for the command line, in
    ``$XDG_CACHE_HOME/locojax/jax`` (default ``~/.cache/locojax/jax``): each command
    compiles the same few kernels, so a second run skips most of that (measured:
    ``identify`` on four trials 51 s -> 20 s, ``synthesize`` 8.0 s -> 5.9 s). A cache
    directory the user already set (``JAX_COMPILATION_CACHE_DIR``) is kept;
    ``LOCOJAX_NO_CACHE=1`` turns it off; an unwritable location just means no cache."""
    import jax

    if os.environ.get("LOCOJAX_NO_CACHE") == "1" or jax.config.jax_compilation_cache_dir:
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = os.path.join(base, "locojax", "jax")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return
    if not os.access(path, os.W_OK):
        return
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # many small kernels add up


# --------------------------------------------------------------------------- commands


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="locojax", prog_name="locojax")
def cli():
    """Identify, synthesise and evaluate human walking models from motion capture.

    A locomotion model (the paper's PS + S1..S5 linear systems) is identified from
    walking trials (BVH, or CMU AMC with an ASF skeleton), then driven by any pelvis path
    to synthesise a full-body walk written as BVH. Units: metres, seconds; y is up.

    Errors print one line, 'locojax: error: ...', and exit non-zero; set
    LOCOJAX_DEBUG=1 for tracebacks. Compiled kernels are cached in
    ~/.cache/locojax/jax (or $XDG_CACHE_HOME/locojax/jax) so later runs start faster;
    LOCOJAX_NO_CACHE=1 turns that off.
    """
    _enable_compilation_cache()


@cli.command()
@click.argument("files", nargs=-1, required=True, metavar="FILE...")
@click.option("--asf", metavar="SKELETON.asf", help="ASF skeleton for AMC trials (default: the single .asf beside each AMC file).")
@click.option("--preset", type=click.Choice(PRESETS), default=DEFAULT_PRESET, show_default=True,
              help="'gait': pelvis rotations relative to the path heading, driven by the stride "
                   "phase, speed and turning (needs trials at several speeds and with turns); "
                   "'heading': the same with the stride phase alone; "
                   "'paper': the paper's literal setup (absolute pelvis rotations in).")
@click.option("--refine/--no-refine", default=None,
              help="Also refine each chain by minimising its simulation error on the trials "
                   "(default: off; about 3x slower, +1.7 points held-out VAF on subject 07).")
@click.option("--fps", type=float, default=120.0, show_default=True, help="Frame rate of AMC trials (AMC files carry none).")
@click.option("--max-order", type=click.IntRange(min=1), default=None, metavar="N",
              help="Cap the order of every model (PS, S1..S5) at N, for few or short "
                   "trials (default: the preset's orders; horizons are lowered to fit the data anyway).")
@click.option("--upright/--keep-posture", default=False, show_default=True,
              help="Remove the walker's lateral tilt when walking straight, at every speed (on the "
                   "trunk's first joint: a constant and a static gain on the speed input; the other "
                   "dynamics are untouched), so the model leans alike into left and right turns. "
                   "Default: keep the subject's own posture.")
@click.option("--spec", "spec_name", metavar="NAME|SPEC.json", default=None,
              help="Chain spec: a shipped one (cmu_asf, cmu_bvh, cmu_motionbuilder) or a JSON file "
                   "that splits your skeleton into the five chains (default: the shipped spec that "
                   "fits the trials' skeleton).")
@click.option("--out", "out", required=True, metavar="MODEL", help="Where to save the identified model.")
def identify(files, asf, preset, refine, fps, max_order, upright, spec_name, out):
    """Identify a locomotion model from walking trials FILE... (BVH or AMC).

    Every trial must have the same skeleton layout (joint names and hierarchy); bone
    lengths may differ. Identification uses all trials at once (multi-experiment
    PO-MOESP) and enforces stability of the chain models.

    With --upright the walker's straight-walk lateral tilt is removed after
    identification (the shipped model is made so); by default the model keeps the
    subject's posture, tilt included.

    Example: locojax identify 07_01.amc 07_02.amc --asf 07.asf --out walk.model
    """
    _check_output(out, "model file")
    identify_locomotion = loco.identify_locomotion
    spec = None if spec_name is None else loco.chains.load_chain_spec(spec_name)
    motions = load_trials(files, asf, fps=fps)
    kwargs = {} if refine is None else {"refine": refine}
    chosen = PRESETS[preset]
    if max_order is not None:
        import dataclasses

        chosen = dataclasses.replace(chosen, orders=tuple(min(n, max_order) for n in chosen.orders))
    progress = _Progress("identify")
    start = time.perf_counter()
    try:
        model = identify_locomotion(
            motions,
            preset=chosen if max_order is not None else preset,
            spec=spec,
            upright=upright,
            progress=progress,
            **kwargs,
        )
    finally:
        progress.close()
    seconds = time.perf_counter() - start
    with atomic_path(out) as tmp:
        model.save(tmp)
    frames = sum(int(m.n_frames) for m in motions)
    extra = ""
    if model.upright is not None:
        extra = f" (upright: removed a straight-walk tilt of {model.upright.tilt:+.2f} deg)"
    click.echo(f"identified a '{preset}' model from {len(motions)} trials ({frames} frames) in {seconds:.1f} s{extra}; wrote {out}")


@cli.command()
@click.option("--model", "model_path", metavar="MODEL", help="Model file from 'locojax identify' (default: the pretrained model).")
@click.option("--path", "spec", required=True, metavar="SPEC",
              help="Pelvis path, segments separated by ';': 'line L' (metres), 'arc R DEG' "
                   "(radius in metres, positive turns left), 'bezier x1 z1 x2 z2 x3 z3', "
                   "'polyline [r=R] x1 z1 ...' (local left/forward metres); end a segment "
                   "with '@V' to walk it at V m/s. "
                   f"Example: '{DEFAULT_PATH_SPEC}'.")
@click.option("--speed", type=float, default=None, metavar="M_PER_S", help="Walking speed in m/s (default: the model's training speed).")
@click.option("--fps", type=float, default=120.0, show_default=True, help="Frame rate of the output.")
@click.option("--out", required=True, metavar="WALK.bvh", help="Output BVH file.")
@click.option("--gif", default=None, metavar="WALK.gif", help="Also write an animated GIF (a 3D view following the walker).")
@click.option("--html", default=None, metavar="WALK.html", help="Also write the walk viewer: one self-contained HTML page to open in a browser.")
@click.option("--cleanup/--no-cleanup", default=True, show_default=True,
              help="Foot-plant clean-up: planted feet held in place by leg IK on the character's own bones.")
@click.option("--swing-clearance", type=float, default=None, metavar="METRES",
              help="With the clean-up: raise each swing foot so that its toe clears the ground by this much "
                   "(default 0.06; 0 keeps the model's own foot height).")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True,
              help="Seed of the stride-to-stride variation of the pelvis: walks of different seeds differ.")
@click.option("--variation/--no-variation", default=True, show_default=True,
              help="Vary each stride as recorded walks do (the model's variation); without it the walk "
                   "repeats one stride exactly.")
def synthesize(model_path, spec, speed, fps, out, gif, html, cleanup, swing_clearance, seed, variation):
    """Synthesise a walk along a path and write it as BVH.

    At most 72,000 frames (10 minutes at 120 fps; frames = path length / speed x fps).

    Example: locojax synthesize --path "line 3; arc 1.5 90; line 2" --out walk.bvh --gif walk.gif
    """
    from .locomotion import parse_path_spec

    parse_path_spec(spec)  # fail on a bad path before loading anything
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise click.BadParameter(f"must be a positive number of m/s, got {speed}", param_hint="--speed")
    if not (math.isfinite(fps) and fps > 0):
        raise click.BadParameter(f"must be a positive number of frames per second, got {fps}", param_hint="--fps")
    if swing_clearance is not None:
        if not cleanup:
            raise click.BadParameter("only applies with the clean-up; drop --no-cleanup", param_hint="--swing-clearance")
        from .locomotion import FootplantOptions

        try:
            cleanup = FootplantOptions(swing_clearance=swing_clearance).validated()
        except ValueError as e:
            raise click.BadParameter(str(e), param_hint="--swing-clearance") from None
    _check_output(out, "BVH output")
    if gif is not None:
        _check_output(gif, "GIF output", suffix=".gif")
    if html is not None:
        _check_output(html, "HTML output", suffix=".html")
    model = _load_model(model_path)
    info = _synthesize_to_files(model, spec, speed, fps, out, gif, html, cleanup, seed if variation else None)
    extra = "".join(f" and {x}" for x in (gif, html) if x)
    click.echo(f"synthesised {info['seconds']:.2f} s ({info['frames']} frames at {fps:g} fps, {info['speed']:.2f} m/s) along '{_short(spec)}'; wrote {out}{extra}")


@cli.command()
@click.option("--model", "model_path", metavar="MODEL", help="Model file (default: the pretrained model).")
@click.argument("files", nargs=-1, required=True, metavar="FILE...")
@click.option("--asf", metavar="SKELETON.asf", help="ASF skeleton for AMC trials.")
@click.option("--fps", type=float, default=120.0, show_default=True, help="Frame rate of AMC trials.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of a table.")
def evaluate(model_path, files, asf, fps, as_json):
    """Evaluate a model on recorded trials FILE... (BVH or AMC).

    Each trial's real pelvis path drives the model (through PS, as in synthesis); the
    initial states come from the first 0.5 s and errors are counted on the rest.
    Reports mean_vaf (%, mean over chains and trials), chains (VAF per chain S1..S5),
    stable (all chain models have spectral radius < 1), foot_skate (fraction of frames
    in which a planted foot slides) and path_error (mean root distance from the path, m),
    then a table of what the model does walking each trial's main path as an artificial
    path beside the recording: speed, cadence, stride length, pelvis bob and sway, lean
    into turns, foot skate (project measure and GMD ratio); see locojax.locomotion.evaluate.
    """
    evaluate_model = loco.evaluate
    motions = load_trials(files, asf, fps=fps)
    model = _load_model(model_path)
    with _Progress("evaluate", f"{len(motions)} trials"):
        result = evaluate_model(model, motions).to_dict()
    _check_metrics(result)
    if as_json:
        click.echo(json.dumps(_jsonable(result)))
    else:
        click.echo(f"evaluated on {len(motions)} trials:")
        _print_metrics(_jsonable(result))


@cli.command()
@click.option("--data", "data_dir", type=click.Path(file_okay=False), default=None, metavar="DIR",
              help="CMU data directory holding 16/16.asf and 16/*.amc (default: $LOCOJAX_CMU_DATA or ../shared/data/cmu if present).")
@click.option("--out-dir", type=click.Path(file_okay=False), default=".", show_default=True, help="Where to write demo.bvh and demo.gif.")
@click.option("--path", "spec", default=DEFAULT_PATH_SPEC, show_default=True, metavar="SPEC", help="Path to walk (see 'locojax synthesize --help').")
def demo(data_dir, out_dir, spec):
    """Synthesise a demo walk (demo.bvh, demo.gif); with CMU data, identify and evaluate too.

    Without data, the pretrained model walks SPEC. With data (--data DIR, or found at
    $LOCOJAX_CMU_DATA or ../shared/data/cmu), a model is first identified from the
    subject 16 trials except the last one (16_47), its held-out metrics on that trial
    are printed, and that model walks SPEC.
    """
    loco.parse_path_spec(spec)
    out = pathlib.Path(out_dir)
    if not out.is_dir():
        raise FileNotFoundError(errno.ENOENT, "output directory does not exist", str(out))
    _check_output(str(out / "demo.bvh"), "BVH output")
    _check_output(str(out / "demo.gif"), "GIF output")
    data = cmu_data_dir(data_dir)
    if data is not None:
        asf, trials = subject_16(data)
        trials = [t for t in trials if t.is_file()]
        if len(trials) < 2:
            raise ValueError(f"{asf.parent}: need at least 2 AMC trials to identify and hold one out, found {len(trials)}")
        train, test = trials[:-1], trials[-1:]
        click.echo(f"identifying a '{DEFAULT_PRESET}' model from {len(train)} CMU subject 16 trials in {asf.parent} ...")
        motions = load_trials([str(t) for t in train], str(asf))
        progress = _Progress("identify")
        start = time.perf_counter()
        try:
            model = loco.identify_locomotion(motions, preset=DEFAULT_PRESET, progress=progress)
        finally:
            progress.close()
        click.echo(f"identified in {time.perf_counter() - start:.1f} s")
        held_out = load_trials([str(t) for t in test], str(asf))
        with _Progress("evaluate", test[0].name):
            result = loco.evaluate(model, held_out).to_dict()
        result.pop("trials", None)
        click.echo(f"held-out metrics on {test[0].name} (initial states from its first 0.5 s):")
        _print_metrics(_jsonable(result))
        click.echo(CMU_ACKNOWLEDGEMENT)
    else:
        click.echo("no CMU data found (pass --data DIR to identify a model); using the pretrained model")
        model = _load_model(None)
    bvh, gif = out / "demo.bvh", out / "demo.gif"
    info = _synthesize_to_files(model, spec, None, 120.0, str(bvh), str(gif))
    click.echo(f"synthesised {info['seconds']:.2f} s of walking along '{_short(spec)}'; wrote {bvh} and {gif}")


# --------------------------------------------------------------------------- viewer


@contextlib.contextmanager
def _viewer_beside(html: str | None, motions, labels, **kwargs):
    """Write the viewer page to a temporary file now and rename it onto ``html`` when
    the enclosing block succeeds, so it appears together with the other outputs or not
    at all. ``html=None`` writes nothing."""
    if html is None:
        yield
        return
    from .viewer import write_html

    with atomic_path(html) as tmp:
        write_html(motions, tmp, labels, **kwargs)
        yield


def _overlay_problem(motions, names) -> str | None:
    """Why these walks cannot be overlaid (different skeletons), or None."""
    first = motions[0].skeleton
    for m, name in zip(motions[1:], names[1:]):
        sk = m.skeleton
        if tuple(sk.names) != tuple(first.names) or tuple(sk.parents) != tuple(first.parents):
            only = sorted(set(sk.names) - set(first.names))
            detail = f", e.g. {', '.join(only[:3])} not in {names[0]}" if only else " connected differently"
            return (f"--overlay needs walks on the same skeleton: {name} has {len(sk.names)} joints, "
                    f"{names[0]} has {len(first.names)}{detail}; leave out --overlay to show them side by side")
    return None


@cli.command()
@click.argument("files", nargs=-1, required=True, metavar="WALK.bvh...")
@click.option("--out", required=True, metavar="WALK.html", help="Output HTML file (self-contained: open it in any browser, no network needed).")
@click.option("--overlay", is_flag=True, help="Draw the walks on top of each other (they need the same skeleton) instead of side by side.")
@click.option("--label", "labels", multiple=True, metavar="NAME", help="Legend name of a walk; give it once per file, in order (default: the file names).")
@click.option("--asf", metavar="SKELETON.asf", help="ASF skeleton for AMC files (default: the single .asf beside each AMC file).")
@click.option("--stride", type=click.IntRange(min=1), default=1, show_default=True, help="Keep every N-th frame (smaller pages for long walks).")
def view(files, out, overlay, labels, asf, stride):
    """Write a 3D viewer page for walks WALK.bvh... (BVH, or AMC with its ASF).

    The page plays the skeletons over a ground grid with their root paths and
    footprints where the feet are planted; drag to orbit, wheel to zoom, play/pause,
    time slider and speed control. Walks are shown side by side (any skeletons) or, with
    --overlay, on top of each other (same skeleton, e.g. recorded vs synthesised).

    Example: locojax view 07_01.bvh synthesised.bvh --overlay --out walks.html
    """
    if labels and len(labels) != len(files):
        raise click.BadParameter(f"give one --label per file: {len(labels)} labels for {len(files)} files", param_hint="--label")
    _check_output(out, "HTML output")
    motions = load_trials(files, asf, show_progress=False)
    names = [pathlib.Path(f).name for f in files]
    problem = _overlay_problem(motions, names) if overlay else None
    if problem:
        raise ValueError(problem)
    from .viewer import write_html

    write_html(motions, out, list(labels) or [pathlib.Path(f).stem for f in files],
               layout="overlay" if overlay else "side", stride=stride, title=" + ".join(names))
    frames = ", ".join(f"{n}: {int(m.n_frames)} frames" for n, m in zip(names, motions))
    click.echo(f"wrote {out} ({frames}; {'overlaid' if overlay else 'side by side'}); open it in a browser")


def main(argv=None) -> None:
    """Console entry point (``[project.scripts] locojax``)."""
    cli.main(args=argv, prog_name="locojax")


if __name__ == "__main__":  # pragma: no cover
    main()
